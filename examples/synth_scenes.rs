//! Writes held-out synthetic scenes to disk, so that the CLI can be run on them exactly as on a
//! real scene: for choosing a parameter on data that is neither trained on nor evaluated on
//! (docs/BENCHMARKS.md, "GSM: which guided pixels pass the consistency check").
//!
//! ```text
//! cargo run --release --example synth_scenes -- OUT [COUNT] [WIDTH] [MAX_DISP] [GROUND]
//! ```
//!
//! Scenes are rendered as `superdense train` renders them (defaults: 192×144, max disparity 24,
//! 10 % textureless layers, 50 % ground planes), from seeds 2⁴¹ + i: a stream that neither the
//! training scenes (seed·1 000 003 + i) nor the held-out ones (seed·1 000 003 + 2⁴⁰ + i) use for
//! any seed below 2¹⁹. Each goes to `OUT/NN/` as `left.png`, `right.png` and `disp.npy`; run it
//! with `superdense run --left OUT/NN/left.png --right OUT/NN/right.png --gt OUT/NN/disp.npy
//! --max-disp MAX_DISP+8 …`.

use std::path::PathBuf;

use anyhow::Context;
use rand::SeedableRng;
use superdense::learn::synth::{render, SynthParams};
use superdense::scene::formats::npy::encode_npy;

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let out = PathBuf::from(
        args.next()
            .context("usage: synth_scenes OUT [COUNT] [WIDTH] [MAX_DISP] [GROUND]")?,
    );
    let count: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(12);
    let w: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(192);
    let max_disp: f32 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(24.0);
    let ground: f32 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(0.5);
    let params = SynthParams {
        max_disp,
        textureless: 0.1,
        ground,
    };
    for i in 0..count {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64((1u64 << 41) + i as u64);
        let scene = render(w, w * 3 / 4, &params, &mut rng);
        let dir = out.join(format!("{i:02}"));
        std::fs::create_dir_all(&dir).with_context(|| format!("{}", dir.display()))?;
        scene.left.save(dir.join("left.png"))?;
        scene.right.save(dir.join("right.png"))?;
        let npy = encode_npy(&scene.disparity).map_err(anyhow::Error::msg)?;
        std::fs::write(dir.join("disp.npy"), npy)?;
    }
    println!(
        "wrote {count} scenes of {w}x{} into {}",
        w * 3 / 4,
        out.display()
    );
    Ok(())
}
