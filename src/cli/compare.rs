//! `superdense run` and `superdense compare`: one expansion, or every one side by side, on one
//! scene, with their records, figures and the comparison table.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use crate::expand::ExpansionId;
use crate::export::table::Table;
use crate::export::{write_atomic, Staging};
use crate::guide::GuidanceId;
use crate::pipeline::{Report, RunOutput, RunRecord};

use super::args::{PipelineArgs, RecordArgs, SceneArgs};
use super::{describe, evaluator, report_json};

#[derive(Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    #[arg(long, value_enum, default_value_t = crate::expand::adhoc::ID)]
    pub expansion: ExpansionId,
    #[arg(long, value_enum, default_value_t = crate::guide::none::ID)]
    pub guidance: GuidanceId,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    #[command(flatten)]
    pub record: RecordArgs,
}

#[derive(Args, Debug)]
pub struct CompareArgs {
    #[command(flatten)]
    pub scene: SceneArgs,
    /// Output folder (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    #[command(flatten)]
    pub record: RecordArgs,
}

pub(crate) fn run(a: RunArgs) -> Result<()> {
    let config = a.pipeline.config();
    config.validate()?;
    let (scene, signal) = a.scene.load()?;
    let params = config.expand.clone();
    describe(&scene, &signal);
    let ev = evaluator(&scene, &signal, &config)?;
    a.record.check(&ev)?;
    let out = ev.run(a.expansion, a.guidance, &params)?;
    let report = ev.report(&params, vec![out.record.clone()]);
    let stage = Staging::new(&a.out)?;
    let files = ev.write_run(stage.folder(), &out)?;
    write_atomic(&stage.path("metrics.json"), &report_json(&report)?)?;
    stage.commit()?;
    let table = comparison_table(&report).markdown();
    println!("{table}");
    a.record.record(&ev, &[&out], table)?;
    eprintln!(
        "wrote metrics.json, {} into {}",
        files.join(", "),
        a.out.display()
    );
    Ok(())
}

pub(crate) fn compare(a: CompareArgs) -> Result<()> {
    let config = a.pipeline.config();
    config.validate()?;
    let (scene, signal) = a.scene.load()?;
    let params = config.expand.clone();
    describe(&scene, &signal);
    let ev = evaluator(&scene, &signal, &config)?;
    a.record.check(&ev)?;
    let guidances = ev.available_guidance();
    let methods = crate::expand::all();
    let bar = ProgressBar::new((methods.len() * guidances.len()) as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut runs = Vec::new();
    let mut outputs = Vec::new();
    for &kind in methods {
        bar.set_message(format!("expanding: {}", kind.as_str()));
        let t0 = Instant::now();
        let expansion = ev.expand(kind, &params)?;
        let t_exp = t0.elapsed().as_secs_f64() * 1000.0;
        for &g in &guidances {
            bar.set_message(format!("{} × {}", kind.as_str(), g.as_str()));
            let out = ev.guide(kind, g, expansion.clone(), t_exp)?;
            runs.push(out.record.clone());
            if a.record.wanted() {
                outputs.push(out);
            }
            bar.inc(1);
        }
    }
    bar.finish_and_clear();
    // Table 6 layout: grouped by guidance, expansions in order within each group.
    runs.sort_by_key(RunRecord::table_order);
    let report = ev.report(&params, runs);
    let table = comparison_table(&report);
    let stage = Staging::new(&a.out)?;
    write_atomic(&stage.path("metrics.json"), &report_json(&report)?)?;
    write_atomic(&stage.path("table.md"), table.markdown().as_bytes())?;
    write_atomic(&stage.path("table.csv"), table.csv().as_bytes())?;
    write_atomic(&stage.path("table.tex"), table.latex().as_bytes())?;
    // The confidence analysis belongs to the expansion: one curve set per method.
    let mut curves: Vec<crate::export::confidence::Curves> = Vec::new();
    for r in &report.runs {
        if let Some(an) = &r.confidence_analysis {
            if !curves.iter().any(|c| c.name == r.expansion.info().label) {
                curves.push(crate::export::confidence::Curves {
                    name: r.expansion.info().label.to_string(),
                    colour: r.expansion.info().colour,
                    analysis: an,
                });
            }
        }
    }
    let mut written = "metrics.json, table.md, table.csv, table.tex".to_string();
    if !curves.is_empty() {
        crate::export::confidence::write_figure(&stage.path("confidence.png"), &curves)?;
        let csv = crate::export::confidence::table(&curves).csv();
        write_atomic(&stage.path("confidence.csv"), csv.as_bytes())?;
        written.push_str(", confidence.png, confidence.csv");
    }
    stage.commit()?;
    println!("{}", table.markdown());
    eprintln!("wrote {written} into {}", a.out.display());
    let refs: Vec<&RunOutput> = outputs.iter().collect();
    a.record.record(&ev, &refs, table.markdown())?;
    Ok(())
}

/// The paper's Table 6 layout of a report (one builder for the CLI and the app).
pub fn comparison_table(report: &Report) -> Table {
    crate::report::ReportTable::comparison(report.base.as_ref(), &report.runs, report.scene.repr)
        .table()
}
