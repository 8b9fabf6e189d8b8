//! Where tract spends its time on an S³ model: the optimised plan's nodes, timed one by one.
//!
//! ```text
//! cargo run --example tract_profile -- [MODEL.onnx] [BATCH] [WIDTH]
//! ```
//!
//! Runs the plan for `[BATCH, C, P, WIDTH]` (P from the model, WIDTH = P by default; a wider
//! input shows what the convolutions cost on long rows) five times on one thread and prints the
//! 12 slowest nodes and the time per patch. docs/BENCHMARKS.md quotes it.

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Instant;

use tract_onnx::prelude::*;
use tract_onnx::tract_core::plan::{eval, SimpleState};

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let path = PathBuf::from(args.next().unwrap_or("assets/models/s3-b4.onnx".into()));
    let batch: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(512);
    let bytes = std::fs::read(&path)?;
    let model =
        superdense::expand::s3::S3Model::from_bytes(&path, path.display().to_string(), &bytes)?;
    let (c, p) = (model.info.spec.channels.len(), model.info.patch);
    let width: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(p);
    let plan = tract_onnx::onnx()
        .model_for_path(&path)?
        .with_input_fact(0, f32::fact([batch, c, p, width]).into())?
        .into_optimized()?
        .into_runnable()?;
    let input: Tensor =
        tract_ndarray::Array4::<f32>::from_shape_fn((batch, c, p, width), |(a, b, y, x)| {
            ((a * 7 + b * 3 + y * 5 + x) % 11) as f32 / 11.0
        })
        .into();
    let mut state = SimpleState::new(&plan)?;
    let mut times: HashMap<usize, f64> = HashMap::new();
    let reps = 5;
    let t0 = Instant::now();
    for _ in 0..reps {
        state.run_plan_with_eval(tvec!(input.clone().into_tvalue()), |s, st, node, inp| {
            let t = Instant::now();
            let r = eval(s, st, node, inp);
            *times.entry(node.id).or_default() += t.elapsed().as_secs_f64();
            r
        })?;
    }
    let total = t0.elapsed().as_secs_f64() / reps as f64;
    let mut by_time: Vec<(usize, f64)> = times.into_iter().collect();
    by_time.sort_by(|a, b| b.1.total_cmp(&a.1));
    let nodes = plan.model().nodes();
    let patches = batch as f64 * width as f64 / p as f64;
    for (id, t) in by_time.iter().take(12) {
        let n = &nodes[*id];
        println!(
            "{:>8.2} ms  {:>5.1} %  {:<16} {}",
            t / reps as f64 * 1e3,
            100.0 * t / reps as f64 / total,
            n.op().name(),
            n.name
        );
    }
    println!(
        "{} on [{batch}, {c}, {p}, {width}]: {:.2} ms per run, {:.4} ms per patch (one thread)",
        path.display(),
        total * 1e3,
        total * 1e3 / patches
    );
    Ok(())
}
