//! How well this project's matcher does on the synthetic training scenes — the number the
//! training data's realism was tuned by (docs/TRAINING.md): real scenes give ≈ 1.2 px.
//!
//! ```text
//! cargo run --example synth_matcher -- [MAX_DISP] [TEXTURELESS] [WIDTH] [GROUND]
//! ```
//!
//! Renders 16 scenes (seeds 0..16, WIDTH×¾WIDTH, 192 by default) as `superdense train` does and
//! prints the matcher's mean error and bad-3 where the right view sees the point, and its mean
//! error in the left band that the right camera does not see.

use rand::SeedableRng;
use superdense::learn::synth::{render, SynthParams};
use superdense::stereo::{match_pair, StereoParams};

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let max_disp: f32 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(24.0);
    let textureless: f32 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(0.1);
    let w: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(192);
    let ground: f32 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(0.0);
    let h = w * 3 / 4;
    let params = SynthParams {
        max_disp,
        textureless,
        ground,
    };
    let ndisp = (max_disp.ceil() as usize + 8).min(w - 1);
    let (mut seen, mut bad, mut n, mut band, mut nb) = (0f64, 0f64, 0f64, 0f64, 0f64);
    for seed in 0..16u64 {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let scene = render(w, h, &params, &mut rng);
        let d = match_pair(&scene.left, &scene.right, ndisp, &StereoParams::default())?.disparity;
        for y in 0..h {
            for x in 0..w {
                let (est, gt) = (d.get(x, y), scene.disparity.get(x, y));
                if !est.is_finite() {
                    continue;
                }
                let e = (est - gt).abs() as f64;
                if (x as f32) < gt {
                    band += e;
                    nb += 1.0;
                } else {
                    seen += e;
                    bad += (e > 3.0) as u8 as f64;
                    n += 1.0;
                }
            }
        }
    }
    println!(
        "max disparity {max_disp}, {:.0} % textureless, {:.0} % ground, {w}x{h}: mean error {:.3} px, bad-3 {:.2} % \
         where the right view sees the point; {:.3} px in the unseen left band ({:.1} % of pixels)",
        textureless * 100.0,
        ground * 100.0,
        seen / n.max(1.0),
        100.0 * bad / n.max(1.0),
        band / nb.max(1.0),
        100.0 * nb / (n + nb).max(1.0)
    );
    Ok(())
}
