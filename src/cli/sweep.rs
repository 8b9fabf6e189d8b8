//! `superdense sweep`: error against sparse density (paper Fig. 7).

use super::args::{PipelineArgs, SceneArgs};
use super::*;

#[derive(Args, Debug, Clone)]
pub struct SweepArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Uniform densities (fractions of the valid GT pixels), comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0.002,0.005,0.01,0.03,0.05,0.15"
    )]
    pub densities: Vec<f64>,
    /// Guidance, comma-separated.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "gsm")]
    pub guidance: Vec<GuidanceId>,
    /// Expansions, comma-separated (default: all).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub expansions: Vec<ExpansionId>,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
}

pub(super) fn sweep(a: SweepArgs) -> Result<()> {
    use crate::export::plot::panels_png;
    if a.scene.sample.is_some() || a.scene.sparse.is_some() || a.scene.lidar.is_some() {
        anyhow::bail!("sweep draws its own uniform signals: drop --sample/--sparse/--lidar");
    }
    let spec = crate::sweep::SweepSpec {
        densities: a.densities.clone(),
        seed: a.scene.seed,
        expansions: if a.expansions.is_empty() {
            crate::expand::all().to_vec()
        } else {
            a.expansions.clone()
        },
        guidance: a.guidance.clone(),
        config: a.pipeline.config(),
    };
    spec.validate()?;
    let scene = Arc::new(load_scene(&a.scene.spec())?);
    let stage = Staging::new(&a.out)?;
    let mut table = Table {
        header: [
            "density",
            "points",
            "expansion",
            "guidance",
            "avg",
            "bad3",
            "avg_edges",
            "bad3_edges",
            "avg_noguide",
            "expanded_density",
            "expand_ms",
        ]
        .map(String::from)
        .to_vec(),
        rows: Vec::new(),
    };
    let mut lines: Vec<Line> = Vec::new();
    let bar = ProgressBar::new(spec.runs() as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    crate::sweep::run(&scene, &spec, &Default::default(), &mut |r| {
        let m = r.metrics.as_ref();
        let key = match r.expansion {
            None => ("matcher D".to_string(), "no hints".to_string()),
            Some(k) => {
                table.rows.push(vec![
                    format!("{:.5}", r.density),
                    r.points.to_string(),
                    k.as_str().into(),
                    r.guidance.as_str().into(),
                    f(m.and_then(|m| m.all.avg), 4),
                    f(m.and_then(|m| m.all.bad3), 3),
                    f(m.and_then(|m| m.edges.avg), 4),
                    f(m.and_then(|m| m.edges.bad3), 3),
                    f(m.and_then(|m| m.noguide.avg), 4),
                    format!("{:.4}", r.expanded_density),
                    format!("{:.1}", r.expand_ms),
                ]);
                bar.set_message(format!(
                    "{:.1} % {} {}",
                    100.0 * r.density,
                    k.as_str(),
                    r.guidance.as_str()
                ));
                bar.inc(1);
                (r.guidance.as_str().to_string(), k.as_str().to_string())
            }
        };
        if let Some((avg, b3)) = m.and_then(|m| m.all.avg.zip(m.all.bad3)) {
            match lines.iter_mut().find(|(k, _)| *k == key) {
                Some((_, v)) => v.push((r.density, avg, b3)),
                None => lines.push((key, vec![(r.density, avg, b3)])),
            }
        }
    })?;
    bar.finish_and_clear();
    let panels = panels(&a, &scene, &lines);
    panels_png(&stage.path("sweep.png"), &panels, 760, 520)?;
    write_atomic(&stage.path("sweep.csv"), table.csv().as_bytes())?;
    write_atomic(&stage.path("sweep.md"), table.markdown().as_bytes())?;
    stage.commit()?;
    println!("{}", table.markdown());
    eprintln!(
        "wrote sweep.csv, sweep.md, sweep.png into {}",
        a.out.display()
    );
    Ok(())
}

/// One line of the figure: (guidance, expansion) → (density, Avg, bad-3); the matcher alone is
/// the reference line.
type Line = ((String, String), Vec<(f64, f64, f64)>);

/// The figure's two panels: Avg and bad-3 against density, one line per method.
fn panels(a: &SweepArgs, scene: &Scene, lines: &[Line]) -> [crate::export::plot::Panel; 2] {
    use crate::export::plot::{Panel, Series};
    let series = |pick: fn(&(f64, f64, f64)) -> f64| -> Vec<Series> {
        lines
            .iter()
            .map(|((g, k), v)| Series {
                name: if g == "matcher D" {
                    "matcher D, no hints".into()
                } else if a.guidance.len() > 1 {
                    format!("{k} ({g})")
                } else {
                    k.clone()
                },
                points: v.iter().map(|p| (p.0, pick(p))).collect(),
                ..Default::default()
            })
            .collect()
    };
    let guide: Vec<&str> = a.guidance.iter().map(|g| g.as_str()).collect();
    let unit = if scene.representation == Representation::Disparity {
        "px"
    } else {
        "m"
    };
    [
        Panel {
            title: format!(
                "{}: Avg error vs density ({})",
                scene.name,
                guide.join(", ")
            ),
            x_label: "sparse density (fraction of valid GT pixels, log)".into(),
            y_label: format!("Avg error, {unit}"),
            series: series(|p| p.1),
            log_x: true,
        },
        Panel {
            title: format!("bad-3 vs density ({})", guide.join(", ")),
            x_label: "sparse density (fraction of valid GT pixels, log)".into(),
            y_label: "bad-3, %".into(),
            series: series(|p| p.2),
            log_x: true,
        },
    ]
}
