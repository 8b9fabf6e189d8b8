//! Which nodes enter the graph where: each node's C' and fixed part, and the relocation vote
//! that moves a far anchor's node to its hint when the anchors around it agree with D.

use super::{GdcParams, GdcStats, Hints};
use crate::Map;

/// The graph's nodes: base pixels in the depth range, with the split of Eq. 10's
/// y = C'·G + (1 − C')·Z' into its fixed part `f` = C'·G and scale `s` = 1 − C' (`s` = 0: an
/// anchor, 1: a node with no hint), and D at each (`z`).
pub(crate) struct Nodes {
    pub pixels: Vec<usize>,
    pub f: Vec<f64>,
    pub s: Vec<f64>,
    pub z: Vec<f64>,
}

impl Nodes {
    /// The nodes of `base` and their C' from `hints` (1 at `raw` pixels); hints farther than
    /// the gate from D are dropped. Counts anchors, soft and gated hints into `stats`.
    pub fn select(
        base: &Map,
        hints: &Hints,
        raw: &[bool],
        p: &GdcParams,
        stats: &mut GdcStats,
    ) -> Nodes {
        let pixels: Vec<usize> = (0..base.data.len())
            .filter(|&i| {
                let z = base.data[i];
                z.is_finite() && z > p.min_depth && z < p.max_depth
            })
            .collect();
        let n = pixels.len();
        let mut f = vec![0.0f64; n];
        let mut s = vec![1.0f64; n];
        for (node, &i) in pixels.iter().enumerate() {
            let g = hints.depth.data[i];
            let c = if raw[i] {
                1.0
            } else {
                hints.confidence.data[i].clamp(0.0, 1.0)
            };
            if !g.is_finite() || !(c > 0.0) {
                continue;
            }
            if (g - base.data[i]).abs() >= p.gate {
                stats.gated += 1;
                continue;
            }
            let c = c as f64;
            if c >= 1.0 - 1e-6 {
                stats.anchors += 1;
                f[node] = g as f64;
                s[node] = 0.0;
            } else {
                stats.soft += 1;
                f[node] = c * g as f64;
                s[node] = 1.0 - c;
            }
        }
        let z = pixels.iter().map(|&i| base.data[i] as f64).collect();
        Nodes { pixels, f, s, z }
    }

    /// The depth each node enters the graph with: D, or an anchor's hint where the hint is far
    /// from D ([`GdcParams::relocate`]) and most of the anchors nearest to it in the image agree
    /// with D ([`anchors_agree`]). Counts the relocated nodes into `stats`.
    pub fn graph_depths(
        &self,
        w: usize,
        h: usize,
        p: &GdcParams,
        stats: &mut GdcStats,
    ) -> Vec<f64> {
        let (f, s, z) = (&self.f, &self.s, &self.z);
        let far = |node: usize| {
            p.relocate > 0.0
                && s[node] == 0.0
                && (f[node] - z[node]).abs() > p.relocate as f64 * z[node]
        };
        // Per pixel: +1 an anchor that agrees with D, −1 one far from it, 0 no anchor.
        let mut vote = vec![0i8; w * h];
        for (node, &i) in self.pixels.iter().enumerate() {
            if s[node] == 0.0 {
                vote[i] = if far(node) { -1 } else { 1 };
            }
        }
        (0..self.pixels.len())
            .map(|node| {
                if !far(node) {
                    return z[node];
                }
                if anchors_agree(&vote, w, h, self.pixels[node]) {
                    stats.relocated += 1;
                    f[node]
                } else {
                    z[node]
                }
            })
            .collect()
    }
}

/// How many anchors nearest in the image vote on whether D is right around a far anchor.
const VOTERS: usize = 10;

/// How far (pixels, Chebyshev) the vote looks for them.
const VOTE_RADIUS: usize = 32;

/// Whether more of the [`VOTERS`] other anchors nearest to `pixel` in the image (rings of
/// growing Chebyshev radius, whole rings, up to [`VOTE_RADIUS`]) agree with D (+1 in `vote`)
/// than are far from it (−1).
fn anchors_agree(vote: &[i8], w: usize, h: usize, pixel: usize) -> bool {
    let (x, y) = ((pixel % w) as isize, (pixel / w) as isize);
    let at = |xx: isize, yy: isize| -> i8 {
        if xx >= 0 && yy >= 0 && (xx as usize) < w && (yy as usize) < h {
            vote[yy as usize * w + xx as usize]
        } else {
            0
        }
    };
    let (mut seen, mut sum) = (0usize, 0i32);
    for r in 1..=VOTE_RADIUS as isize {
        let ring = (-r..=r)
            .flat_map(|d| [at(x + d, y - r), at(x + d, y + r)])
            .chain((1 - r..r).flat_map(|d| [at(x - r, y + d), at(x + r, y + d)]));
        for v in ring.filter(|&v| v != 0) {
            seen += 1;
            sum += v as i32;
        }
        if seen >= VOTERS {
            break;
        }
    }
    sum > 0
}
