//! The matcher and cost-volume guidance on the bundled sample (real data).

use superdense::guide::gsm::{self, GsmParams};
use superdense::scene::{load_scene, SceneSpec};
use superdense::stereo::{self, cost, sgm, StereoParams};
use superdense::Map;

/// A correct hint at a pixel moves that pixel's winner-takes-all disparity to the hint: GSM with
/// the GT disparity at 500 pixels where the unguided matcher is wrong by more than 3 px.
#[test]
fn a_correct_hint_moves_the_wta_disparity_to_the_hint() {
    let scene = load_scene(&SceneSpec::default()).unwrap();
    let (left, right, gt) = (
        &scene.left,
        scene.right.as_ref().unwrap(),
        scene.gt.as_ref().unwrap(),
    );
    let p = StereoParams {
        uniqueness: 0,
        lr_check: false,
        speckle_size: 0,
        fill: false,
        ..Default::default()
    };
    let raw = cost::matching_cost(left, right, 64, &p);
    let gray = stereo::gray(left);
    let base = stereo::disparity_from_aggregated(&[&sgm::aggregate(&raw, &gray, &p)], &p).disparity;
    let (w, h) = (scene.width(), scene.height());
    let mut hints = Map::invalid(w, h);
    let mut picked = Vec::new();
    'outer: for y in (10..h - 10).step_by(7) {
        for x in (70..w - 10).step_by(11) {
            let g = gt.get(x, y);
            if !g.is_nan() && (base.get(x, y) - g).abs() > 3.0 {
                hints.set(x, y, g);
                picked.push((x, y));
                if picked.len() == 500 {
                    break 'outer;
                }
            }
        }
    }
    assert!(
        picked.len() > 100,
        "only {} wrong pixels found",
        picked.len()
    );
    let guided = gsm::gsm(&raw, &hints, &GsmParams::default()).unwrap();
    let d = stereo::disparity_from_aggregated(&[&sgm::aggregate(&guided, &gray, &p)], &p).disparity;
    let moved = picked
        .iter()
        .filter(|&&(x, y)| (d.get(x, y) - hints.get(x, y)).abs() <= 1.0)
        .count();
    assert!(
        moved * 100 >= picked.len() * 95,
        "{moved} of {} hinted pixels within 1 px of their hint",
        picked.len()
    );
}
