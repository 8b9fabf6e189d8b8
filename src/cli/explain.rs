//! `superdense explain`: the contribution inspector at one pixel, for each chosen expansion —
//! explain.json (every source: position, d_k, C_k at the pixel, weight share, same surface by
//! the GT; the Eq. 1 sums, G_exp, C, GT, error) and a zoomed PNG of the neighbourhood with the
//! sources drawn.

use super::args::{EvalArgs, SceneArgs};
use super::*;
use crate::expand::explain::Explanation;
use crate::export::figure::render_explanation;

#[derive(Args, Debug)]
pub struct ExplainArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// The pixel's column.
    #[arg(long)]
    pub x: usize,
    /// The pixel's row.
    #[arg(long)]
    pub y: usize,
    /// Expansions, comma-separated (default: all).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub expansions: Vec<ExpansionId>,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Half-size (px) of the neighbourhood the PNG shows (any size: cut at the image's
    /// borders).
    #[arg(long, default_value_t = 12)]
    pub window: usize,
    /// Screen pixels per image pixel in the PNG: clamped to 1..=64, and lowered (down to 1)
    /// to keep the PNG within 4096 px a side.
    #[arg(long, default_value_t = 16)]
    pub zoom: u32,
    #[command(flatten)]
    pub expand: ExpandArgs,
    #[command(flatten)]
    pub eval: EvalArgs,
}

pub(super) fn explain(a: ExplainArgs) -> Result<()> {
    // Expansion only: no matcher, no guidance.
    let config = PipelineConfig {
        expand: a.expand.config.clone(),
        eval: a.eval.params(),
        stereo: None,
        ..Default::default()
    };
    config.validate()?;
    let (scene, signal) = a.scene.load()?;
    describe(&scene, &signal);
    let ev = Evaluator::new(scene.clone(), signal.clone(), &config)?;
    let methods = if a.expansions.is_empty() {
        crate::expand::all().to_vec()
    } else {
        a.expansions.clone()
    };
    let mut all: Vec<Explanation> = Vec::new();
    for &m in &methods {
        all.push(ev.explain(m, &config.expand, a.x, a.y)?);
    }
    let stage = Staging::new(&a.out)?;
    let mut files = vec!["explain.json".to_string()];
    let (lo, hi) = ev.display_range();
    for e in &all {
        let name = format!("explain_{}.png", e.expansion);
        let img = render_explanation(&scene.left, e, a.window, a.zoom, (lo, hi));
        export::write_png(&stage.path(&name), &img)?;
        files.push(name);
    }
    let doc = serde_json::json!({
        "scene": scene.name,
        "representation": scene.representation.as_str(),
        "unit": scene.representation.unit(),
        "x": a.x,
        "y": a.y,
        "signal": signal.source,
        "explanations": all,
    });
    let text = serde_json::to_string_pretty(&doc).context("explain.json")?;
    write_atomic(&stage.path("explain.json"), text.as_bytes())?;
    stage.commit()?;
    println!("{}", explain_table(&all).markdown());
    eprintln!("wrote {} into {}", files.join(", "), a.out.display());
    Ok(())
}

/// One row per expansion: the pixel's value, C, the error and its sources.
pub(super) fn explain_table(all: &[Explanation]) -> Table {
    let opt = |v: Option<f32>, d: usize| v.map_or("-".to_string(), |v| format!("{v:.d$}"));
    Table {
        header: [
            "expansion",
            "rule",
            "G_exp",
            "C",
            "GT",
            "error",
            "sources",
            "across edge",
            "share across",
        ]
        .map(String::from)
        .to_vec(),
        rows: all
            .iter()
            .map(|e| {
                let across: f64 = e.across_edge().map(|s| s.share).sum::<f64>() + 0.0;
                let known = e.sources.iter().any(|s| s.same_surface.is_some());
                vec![
                    e.expansion.clone(),
                    format!("{:?}", e.rule).to_lowercase(),
                    opt(e.value, 3),
                    format!("{:.3}", e.confidence),
                    opt(e.gt, 3),
                    opt(e.error, 3),
                    e.sources.len().to_string(),
                    if known {
                        e.across_edge().count().to_string()
                    } else {
                        "-".into()
                    },
                    if known {
                        format!("{across:.3}")
                    } else {
                        "-".into()
                    },
                ]
            })
            .collect(),
    }
}
