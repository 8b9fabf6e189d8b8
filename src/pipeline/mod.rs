//! Scene → sparse signal → expansion → guidance → metrics, and the report that records it.

use crate::scene::Scene;
use crate::stereo::{self};
use crate::Result;

mod config;
mod evaluator;
mod record;
#[cfg(feature = "rerun")]
mod rerun_log;
mod slices;

pub use self::config::{describe_for_people, setting_help, EvalParams, PipelineConfig};
pub use self::evaluator::{Evaluator, RunMaps};
pub use self::record::{
    BaseRecord, ExpandedStats, Report, RunOutput, RunRecord, S3ModelRecord, SceneInfo, Timings,
    IMPROVED_THRESHOLDS,
};
#[cfg(feature = "rerun")]
pub use self::rerun_log::scene_log;
pub use self::slices::{SliceVolumes, Slices};

/// The matcher's memory plan for a scene under a configuration (`None`: the matcher does not
/// run); an error when the pair would exceed the memory budget even streamed.
pub fn stereo_plan(scene: &Scene, config: &PipelineConfig) -> Result<Option<stereo::Plan>> {
    match (&config.stereo, &scene.right, scene.max_disp) {
        (Some(p), Some(_), Some(ndisp)) => Ok(Some(p.plan(
            scene.width(),
            scene.height(),
            ndisp as usize,
        )?)),
        _ => Ok(None),
    }
}

#[cfg(test)]
mod tests {
    use super::evaluator::top_quarter_error;
    use super::*;
    use crate::expand::{self, ExpandConfig};
    use crate::scene::{load_scene, SceneSpec};
    use crate::signal::{build_signal, SampleSpec};

    /// The rule itself: a quarter of the band's pixels, the most confident ones, ties in pixel
    /// order; none when fewer pixels of the band were expanded.
    #[test]
    fn the_edge_error_takes_the_most_confident_quarter_of_the_band() {
        let mut band = vec![(0.2, 9.0), (0.9, 1.0), (0.5, 4.0), (0.9, 3.0), (0.1, 7.0)];
        // 12 band pixels: k = 3 → C 0.9 (1.0), 0.9 (3.0), 0.5 (4.0).
        assert_eq!(top_quarter_error(&mut band.clone(), 12), Some(8.0 / 3.0));
        // 4 band pixels: k = 1 → the first of the tied 0.9s, in pixel order.
        assert_eq!(top_quarter_error(&mut band.clone(), 4), Some(1.0));
        assert_eq!(top_quarter_error(&mut band, 24), None);
        assert_eq!(top_quarter_error(&mut [], 3), None);
    }

    #[test]
    fn edge_error_at_matched_density_needs_a_quarter_of_the_band() {
        let scene = load_scene(&SceneSpec {
            scale: Some(0.5),
            ..Default::default()
        })
        .unwrap();
        let signal = build_signal(&scene, Some(SampleSpec::Uniform(0.05)), 0).unwrap();
        let config = PipelineConfig {
            stereo: None,
            ..Default::default()
        };
        let ev = Evaluator::new(scene.into(), signal.into(), &config).unwrap();
        let p = ExpandConfig::default();
        let run = |k| {
            ev.run(k, crate::guide::none::ID, &p)
                .unwrap()
                .record
                .expanded
        };
        // The raw signal expands nothing: no quarter of the band to rank.
        assert_eq!(run(expand::none::ID).edge_top_quarter_error, None);
        // Nearest and ad-hoc (L = 8) cover a quarter of the band: their most confident quarter
        // has an error.
        let n = run(expand::nearest::ID);
        let top = n
            .edge_top_quarter_error
            .expect("nearest covers a quarter of the band");
        assert!(top.is_finite() && top >= 0.0);
        let a = run(expand::adhoc::ID).edge_top_quarter_error;
        assert!(a.is_some_and(|a| a.is_finite()));
    }
}
