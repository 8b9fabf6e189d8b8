//! The matcher and cost-volume guidance on the bundled sample (real data).

use superdense::guide::gsm::{self, GsmParams};
use superdense::registry::Params;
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

/// GSM's consistency check: with the default trust (every guided pixel that agrees with its
/// hint skips the check) the nearest expansion keeps more of its guided pixels than with
/// `trust` = 1 (only the sparse points themselves), and the hole-filled result is closer to
/// the GT — on the real sample, at half size. The raw signal (C = 1 at its points only) is the
/// same under both rules.
#[test]
fn trusting_agreeing_guided_pixels_keeps_them_through_the_consistency_check() {
    use superdense::expand::{nearest, none, ExpandConfig};
    use superdense::pipeline::{Evaluator, PipelineConfig};
    use superdense::signal::{build_signal, SampleSpec};

    let scene = load_scene(&SceneSpec {
        scale: Some(0.5),
        ..Default::default()
    })
    .unwrap();
    let signal = build_signal(&scene, Some(SampleSpec::Uniform(0.15)), 0).unwrap();
    let run = |kind, trust| {
        let gsm = GsmParams {
            trust,
            ..GsmParams::default()
        };
        assert!(gsm.validate().is_ok());
        let mut config = PipelineConfig::default();
        config.guide.set(superdense::guide::gsm::ID, &gsm);
        let ev = Evaluator::new(scene.clone().into(), signal.clone().into(), &config).unwrap();
        let r = ev
            .run(kind, superdense::guide::gsm::ID, &ExpandConfig::default())
            .unwrap()
            .record;
        (
            r.stats["stereo_raw_density"].as_f64().unwrap(),
            r.metrics.unwrap().all.avg.unwrap(),
        )
    };
    assert_eq!(GsmParams::default().trust, 0.0);
    let (kept_all, avg_all) = run(nearest::ID, 0.0);
    let (kept_points, avg_points) = run(nearest::ID, 1.0);
    assert!(
        kept_all > kept_points + 0.02,
        "kept {kept_all:.3} with trust 0, {kept_points:.3} with trust 1"
    );
    assert!(
        avg_all < avg_points,
        "Avg {avg_all:.3} px with trust 0, {avg_points:.3} px with trust 1"
    );
    assert_eq!(run(none::ID, 0.0), run(none::ID, 1.0));
    for bad in [-0.1, 1.5, f32::NAN] {
        let p = GsmParams {
            trust: bad,
            ..GsmParams::default()
        };
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("gsm_trust"), "{e}");
    }
}

/// Keeping the volumes changes nothing the matcher returns: the disparity is `match_pair`'s, the
/// raw volume is the matching cost, and the kept total is `sgm::aggregate` of it.
#[test]
fn keeping_the_volumes_matches_like_match_pair() {
    let scene = load_scene(&SceneSpec::default()).unwrap();
    let (left, right) = (&scene.left, scene.right.as_ref().unwrap());
    let p = StereoParams::default();
    let (kept, raw, total) = stereo::match_pair_keeping_volumes(left, right, 64, &p).unwrap();
    let plain = stereo::match_pair(left, right, 64, &p).unwrap();
    assert!(kept
        .disparity
        .data
        .iter()
        .zip(&plain.disparity.data)
        .all(|(a, b)| a == b || (a.is_nan() && b.is_nan())));
    assert!(raw.data == cost::matching_cost(left, right, 64, &p).data);
    assert!(total.data == sgm::aggregate(&raw, &stereo::gray(left), &p).data);
}

/// The streamed matcher (`--mem-budget` below the whole volume) gives bit for bit the maps of
/// the full-volume one on the real sample: the unguided base D, GSM with the raw signal and S³
/// GSM with an expansion (both views guided), and the cost-volume slices. A budget that cannot
/// hold even the streamed matcher is refused before anything runs, naming the size and the flag.
#[test]
fn the_streamed_matcher_equals_the_full_volume_on_the_sample() {
    use superdense::expand::{adhoc, none, ExpandConfig};
    use superdense::guide;
    use superdense::pipeline::{stereo_plan, Evaluator, PipelineConfig};
    use superdense::signal::{build_signal, SampleSpec};
    use superdense::stereo::Plan;

    let scene = std::sync::Arc::new(load_scene(&SceneSpec::default()).unwrap());
    let signal =
        std::sync::Arc::new(build_signal(&scene, Some(SampleSpec::Uniform(0.15)), 0).unwrap());
    let config = |mib: u64| PipelineConfig {
        stereo: Some(StereoParams {
            mem_budget_mib: mib,
            ..Default::default()
        }),
        ..Default::default()
    };
    let (full, streamed) = (config(2048), config(100));
    assert_eq!(stereo_plan(&scene, &full).unwrap(), Some(Plan::Full));
    assert!(matches!(
        stereo_plan(&scene, &streamed).unwrap(),
        Some(Plan::Streamed { .. })
    ));
    let bits = |m: &Map| m.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    let a = Evaluator::new(scene.clone(), signal.clone(), &full).unwrap();
    let b = Evaluator::new(scene.clone(), signal.clone(), &streamed).unwrap();
    let base = bits(a.base().unwrap());
    assert_eq!(base, bits(b.base().unwrap()), "base D");
    // Not a constant map: the comparison can fail.
    assert!(a
        .base()
        .unwrap()
        .valid_range()
        .is_some_and(|(lo, hi)| hi - lo > 10.0));
    let e = ExpandConfig::default();
    for kind in [none::ID, adhoc::ID] {
        let ra = a.run(kind, guide::gsm::ID, &e).unwrap();
        let rb = b.run(kind, guide::gsm::ID, &e).unwrap();
        assert_eq!(bits(&ra.output), bits(&rb.output), "{kind:?} under GSM");
        assert_ne!(bits(&ra.output), base, "GSM changed something");
    }
    let (sa, sb) = (
        a.slices(adhoc::ID, &e, 250, 400).unwrap(),
        b.slices(adhoc::ID, &e, 250, 400).unwrap(),
    );
    for (va, vb) in sa.volumes.iter().zip(&sb.volumes) {
        assert_eq!(va.name, vb.name);
        assert!(
            va.agg_row == vb.agg_row && va.cost_row == vb.cost_row,
            "{} slice",
            va.name
        );
        assert!(va.agg_curve == vb.agg_curve && va.curve == vb.curve);
    }

    // 5 paths (one pass from the top when streamed): the same equality, and not the 8 paths' D.
    let five = |mib: u64| PipelineConfig {
        stereo: Some(StereoParams {
            mem_budget_mib: mib,
            paths: 5,
            ..Default::default()
        }),
        ..Default::default()
    };
    let (fa, fb) = (five(2048), five(100));
    assert!(matches!(
        stereo_plan(&scene, &fb).unwrap(),
        Some(Plan::Streamed { .. })
    ));
    let a5 = Evaluator::new(scene.clone(), signal.clone(), &fa).unwrap();
    let b5 = Evaluator::new(scene.clone(), signal.clone(), &fb).unwrap();
    let base5 = bits(a5.base().unwrap());
    assert_eq!(base5, bits(b5.base().unwrap()), "base D, 5 paths");
    assert_ne!(base5, base, "5 paths are not 8");
    let e = ExpandConfig::default();
    let (ra, rb) = (
        a5.run(adhoc::ID, guide::gsm::ID, &e).unwrap(),
        b5.run(adhoc::ID, guide::gsm::ID, &e).unwrap(),
    );
    assert_eq!(
        bits(&ra.output),
        bits(&rb.output),
        "ad-hoc under GSM, 5 paths"
    );

    let e = Evaluator::new(scene.clone(), signal, &config(10))
        .err()
        .expect("refused");
    assert!(e.is_bad_input());
    let msg = e.to_string();
    assert!(
        msg.contains("mem_budget") && msg.contains("741x500") && msg.contains("10 MiB"),
        "{msg}"
    );
}

/// The plan for a full-size Middlebury 2014 pair (2964×2000) under the default budget: 240 and
/// 960 disparities (the issue's `--scale 4 --max-disp 240`) stream within it; 1 200 are refused,
/// naming the size, unless with 5 paths (no checkpoints to hold).
#[test]
fn full_size_pairs_stream_within_the_default_budget() {
    use superdense::stereo::Plan;
    let p = StereoParams::default();
    for ndisp in [240, 960] {
        assert!(
            matches!(p.plan(2964, 2000, ndisp), Ok(Plan::Streamed { .. })),
            "{ndisp} disparities: {:?}",
            p.plan(2964, 2000, ndisp)
        );
    }
    let refused = p.plan(2964, 2000, 1200).expect_err("over the budget");
    let msg = refused.to_string();
    assert!(msg.contains("2964x2000") && msg.contains("1200"), "{msg}");
    let five = StereoParams {
        paths: 5,
        ..Default::default()
    };
    assert!(matches!(
        five.plan(2964, 2000, 1200),
        Ok(Plan::Streamed { .. })
    ));
}
