//! The density sweep (paper Fig. 7): uniform signals drawn from the GT at several densities,
//! each expansion under each guidance, evaluated; plus the matcher alone as the reference.
//! The CLI's `sweep` writes it as CSV / Markdown / PNG, the app plots it.

use crate::control::Control;
use crate::expand::ExpansionId;
use crate::guide::GuidanceId;
use crate::metrics::RegionMetrics;
use crate::pipeline::{Evaluator, PipelineConfig};
use crate::scene::Scene;
use crate::signal::{build_signal, SampleSpec};
use crate::{Error, Result};

/// What to sweep.
#[derive(Clone, Debug)]
pub struct SweepSpec {
    /// Uniform densities, fractions of the valid GT pixels, each in (0, 1].
    pub densities: Vec<f64>,
    pub seed: u64,
    pub expansions: Vec<ExpansionId>,
    pub guidance: Vec<GuidanceId>,
    /// Every expansion, evaluation, matcher and guidance setting.
    pub config: PipelineConfig,
}

impl SweepSpec {
    /// The densities of the paper's Fig. 7 range (0.2 % to 15 %).
    pub const FIG7: [f64; 6] = [0.002, 0.005, 0.01, 0.03, 0.05, 0.15];

    pub fn validate(&self) -> Result<()> {
        if self.densities.is_empty() || self.densities.iter().any(|d| !(*d > 0.0 && *d <= 1.0)) {
            return Err(Error::param("densities", "every density must be in (0, 1]"));
        }
        if self.expansions.is_empty() || self.guidance.is_empty() {
            return Err(Error::input("sweep", "needs an expansion and a guidance"));
        }
        self.config.validate()
    }

    /// Runs in the sweep (the matcher's reference rows not counted).
    pub fn runs(&self) -> usize {
        self.densities.len() * self.expansions.len() * self.guidance.len()
    }
}

/// One evaluated point of the sweep.
#[derive(Clone, Debug)]
pub struct SweepRow {
    /// Points as a fraction of the valid GT pixels (the requested density, as drawn).
    pub density: f64,
    pub points: usize,
    /// `None`: the matcher's D alone (no hints), the reference line.
    pub expansion: Option<ExpansionId>,
    pub guidance: GuidanceId,
    pub metrics: Option<RegionMetrics>,
    pub expanded_density: f64,
    pub expand_ms: f64,
}

/// Runs the sweep on `scene` (which needs a GT to draw from and to evaluate against).
/// `control` counts runs and can stop the sweep between runs (and inside S³'s network);
/// `on_row` sees each row as it is done.
pub fn run(
    scene: &std::sync::Arc<Scene>,
    spec: &SweepSpec,
    control: &Control,
    on_row: &mut dyn FnMut(&SweepRow),
) -> Result<Vec<SweepRow>> {
    spec.validate()?;
    if scene.gt.is_none() {
        return Err(Error::input(
            "sweep",
            format!("{} has no ground truth to draw signals from", scene.name),
        ));
    }
    control.set_total(spec.runs());
    let mut rows = Vec::new();
    for &d in &spec.densities {
        control.check()?;
        let signal = std::sync::Arc::new(build_signal(
            scene,
            Some(SampleSpec::Uniform(d)),
            spec.seed,
        )?);
        let ev = Evaluator::new(scene.clone(), signal.clone(), &spec.config)?;
        let density = signal
            .info(scene.gt.as_ref())
            .density_of_valid_gt
            .unwrap_or(d);
        let points = signal.points.len();
        if let Some(m) = ev
            .report(&spec.config.expand, vec![])
            .base
            .and_then(|b| b.metrics)
        {
            let row = SweepRow {
                density,
                points,
                expansion: None,
                guidance: crate::guide::none::ID,
                metrics: Some(m),
                expanded_density: 0.0,
                expand_ms: 0.0,
            };
            on_row(&row);
            rows.push(row);
        }
        for &g in &spec.guidance {
            for &k in &spec.expansions {
                // S³ counts its patches on a control of its own; this one counts runs.
                let inner = Control {
                    cancel: control.cancel.clone(),
                    ..Control::default()
                };
                let out = ev.run_with(k, g, &spec.config.expand, &inner)?;
                let r = &out.record;
                let row = SweepRow {
                    density,
                    points,
                    expansion: Some(k),
                    guidance: g,
                    metrics: r.metrics.clone(),
                    expanded_density: r.expanded.density,
                    expand_ms: r.timings_ms.expansion,
                };
                on_row(&row);
                rows.push(row);
                control.advance(1);
            }
        }
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{load_scene, SceneSpec};

    #[test]
    fn a_sweep_has_a_row_per_run_plus_the_matcher_and_stops_when_cancelled() {
        let scene = std::sync::Arc::new(
            load_scene(&SceneSpec {
                scale: Some(0.25),
                ..Default::default()
            })
            .unwrap(),
        );
        let spec = SweepSpec {
            densities: vec![0.02, 0.15],
            seed: 0,
            expansions: vec![crate::expand::none::ID, crate::expand::nearest::ID],
            guidance: vec![crate::guide::output::ID],
            config: PipelineConfig::default(),
        };
        let c = Control::new();
        let mut seen = 0;
        let rows = run(&scene, &spec, &c, &mut |_| seen += 1).unwrap();
        assert_eq!(rows.len(), 2 * (2 + 1));
        assert_eq!(seen, rows.len());
        assert_eq!(c.progress(), Some((4, 4)));
        let avg = |k: Option<ExpansionId>, d: usize| {
            rows.iter()
                .filter(|r| r.expansion == k)
                .nth(d)
                .and_then(|r| r.metrics.as_ref())
                .and_then(|m| m.all.avg)
                .unwrap()
        };
        // More hints help nearest-guided output; the matcher's row does not change with density.
        assert!(
            avg(Some(crate::expand::nearest::ID), 1) < avg(Some(crate::expand::nearest::ID), 0)
        );
        assert_eq!(avg(None, 0), avg(None, 1));
        assert!(rows[3].density > rows[0].density);

        let stop = Control::new();
        stop.cancel();
        assert!(matches!(
            run(&scene, &spec, &stop, &mut |_| {}),
            Err(Error::Cancelled)
        ));
        let bad = SweepSpec {
            densities: vec![0.0],
            ..spec
        };
        assert!(run(&scene, &bad, &c, &mut |_| {}).is_err());
    }
}
