//! `superdense slice`: cost-volume slices along a row and cost curves at a pixel.

use super::args::{SceneArgs, StereoArgs};
use super::*;
use crate::guide::GuideArgs;

#[derive(Args, Debug)]
pub struct SliceArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Image row of the x–d slices.
    #[arg(long)]
    pub row: usize,
    /// Pixel of the cost curves (default: the middle of the row).
    #[arg(long)]
    pub x: Option<usize>,
    /// The expansion that drives the S³-guided volume.
    #[arg(long, value_enum, default_value_t = crate::expand::adhoc::ID)]
    pub expansion: ExpansionId,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub expand: ExpandArgs,
    #[command(flatten)]
    pub stereo: StereoArgs,
    /// Every guidance's own flags (GSM's --gsm-*, GDC's --gdc-*), from the registry.
    #[command(flatten)]
    pub guide: GuideArgs,
}

pub(super) fn slice(a: SliceArgs) -> Result<()> {
    let config = PipelineConfig {
        expand: a.expand.config.clone(),
        eval: EvalParams::default(),
        stereo: Some(a.stereo.params().unwrap_or_default()),
        guide: a.guide.config.clone(),
    };
    config.validate()?;
    let (scene, signal) = a.scene.load()?;
    let params = config.expand.clone();
    describe(&scene, &signal);
    let ev = Evaluator::new(scene.clone(), signal.clone(), &config)?;
    let x = a.x.unwrap_or(scene.width() / 2);
    let bar = spinner("aggregating raw, GSM and S³ volumes");
    let s = ev.slices(a.expansion, &params, a.row, x);
    bar.finish_and_clear();
    let s = s?;
    let stage = Staging::new(&a.out)?;
    let mut files = Vec::new();
    let none = vec![f32::NAN; s.gt_row.len()];
    for v in &s.volumes {
        // Green marks what guided this volume: nothing, the raw signal (GSM), G_exp (S³).
        let hints = match v.name {
            "gsm" => &s.sparse_row,
            "s3" => &s.hint_row,
            _ => &none,
        };
        for (kind, row) in [("cost", &v.cost_row), ("aggregated", &v.agg_row)] {
            let name = format!("slice_{}_{}.png", v.name, kind);
            let img = figure::render_slice(row, s.ndisp, &s.gt_row, hints, x);
            export::write_png(&stage.path(&name), &img)?;
            files.push(name);
        }
    }
    write_atomic(&stage.path("curves.csv"), curves_csv(&s).as_bytes())?;
    stage.commit()?;
    eprintln!(
        "row {}, x {}: GT {}, {} hint {} (C {:.2}); wrote {} and curves.csv into {}",
        s.row,
        s.x,
        s.gt_row[x],
        s.expansion,
        s.hint_row[x],
        s.conf_row[x],
        files.join(", "),
        a.out.display()
    );
    Ok(())
}

/// Cost curves at the chosen pixel, one row per disparity.
fn curves_csv(s: &Slices) -> String {
    let mut t = Table {
        header: vec!["d".into()],
        rows: (0..s.ndisp).map(|d| vec![d.to_string()]).collect(),
    };
    for v in &s.volumes {
        t.header.push(v.name.to_string());
        t.header.push(format!("{}_aggregated", v.name));
        for (d, r) in t.rows.iter_mut().enumerate() {
            r.push(v.curve[d].to_string());
            r.push(v.agg_curve[d].to_string());
        }
    }
    format!(
        "# row {}, x {}, gt_disparity {}, {}_hint {}, confidence {}\n{}",
        s.row,
        s.x,
        s.gt_row[s.x],
        s.expansion,
        s.hint_row[s.x],
        s.conf_row[s.x],
        t.csv()
    )
}
