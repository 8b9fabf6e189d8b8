//! Synthetic training scenes: random textured, slanted planes that occlude each other,
//! rendered as a rectified stereo pair with exact disparity (a small stand-in for SceneFlow).
//!
//! Every layer is a plane d(x, y) = a + b·x + c·y in left-image coordinates with a shape (an
//! ellipse or a rotated rectangle) and a procedural texture, both defined on the left image.
//! A left pixel shows the layer with the largest disparity that covers it; a right pixel x_r
//! shows, for each layer, the left point x_l = (x_r + a + c·y) / (1 − b) (so that
//! x_l − d(x_l, y) = x_r), again the nearest one. Disparity is exact, occlusions are real.

use image::{Rgb, RgbImage};
use rand::Rng;
use rand_distr::{Distribution, Normal};

use crate::Map;

/// A rendered pair.
pub struct SynthScene {
    pub left: RgbImage,
    pub right: RgbImage,
    /// Left disparity, px, valid everywhere.
    pub disparity: Map,
}

enum Shape {
    /// Whole image.
    All,
    /// The rows below `y` (a ground plane under a horizon).
    Below { y: f32 },
    Ellipse {
        cx: f32,
        cy: f32,
        rx: f32,
        ry: f32,
        cos: f32,
        sin: f32,
    },
    Rect {
        cx: f32,
        cy: f32,
        hx: f32,
        hy: f32,
        cos: f32,
        sin: f32,
    },
}

impl Shape {
    fn contains(&self, x: f32, y: f32) -> bool {
        match *self {
            Shape::All => true,
            Shape::Below { y: horizon } => y >= horizon,
            Shape::Ellipse {
                cx,
                cy,
                rx,
                ry,
                cos,
                sin,
            } => {
                let (u, v) = rot(x - cx, y - cy, cos, sin);
                (u / rx).powi(2) + (v / ry).powi(2) <= 1.0
            }
            Shape::Rect {
                cx,
                cy,
                hx,
                hy,
                cos,
                sin,
            } => {
                let (u, v) = rot(x - cx, y - cy, cos, sin);
                u.abs() <= hx && v.abs() <= hy
            }
        }
    }
}

fn rot(x: f32, y: f32, cos: f32, sin: f32) -> (f32, f32) {
    (cos * x + sin * y, -sin * x + cos * y)
}

/// A wave of the texture: amplitude × f(k·(x, y) + φ), f = sin or a hard stripe.
struct Wave {
    kx: f32,
    ky: f32,
    phase: f32,
    amp: [f32; 3],
    stripe: bool,
}

struct Texture {
    base: [f32; 3],
    waves: Vec<Wave>,
    /// Value noise: a lattice of random colours, `cell` px apart, bilinearly interpolated.
    noise: Vec<[f32; 3]>,
    noise_w: usize,
    cell: f32,
}

impl Texture {
    fn random(rng: &mut impl Rng, w: usize, h: usize, textureless: f32) -> Texture {
        let base = [
            rng.random_range(20.0..235.0),
            rng.random_range(20.0..235.0),
            rng.random_range(20.0..235.0),
        ];
        // Some surfaces are nearly textureless: where matching fails and hints matter.
        let strength: f32 = if rng.random::<f32>() < textureless {
            rng.random_range(0.0..6.0)
        } else {
            rng.random_range(10.0..60.0)
        };
        let waves = (0..rng.random_range(1..4))
            .map(|_| {
                let f: f32 = rng.random_range(0.03..0.9);
                let th: f32 = rng.random_range(0.0..std::f32::consts::PI);
                let a = strength * rng.random_range(0.3..1.0);
                let tint: [f32; 3] = [
                    rng.random_range(0.3..1.0),
                    rng.random_range(0.3..1.0),
                    rng.random_range(0.3..1.0),
                ];
                Wave {
                    kx: f * th.cos(),
                    ky: f * th.sin(),
                    phase: rng.random_range(0.0..6.3),
                    amp: [a * tint[0], a * tint[1], a * tint[2]],
                    stripe: rng.random::<f32>() < 0.3,
                }
            })
            .collect();
        let cell: f32 = rng.random_range(1.5..10.0);
        let noise_w = (w as f32 * 1.5 / cell) as usize + 3;
        let noise_h = (h as f32 / cell) as usize + 3;
        let na = strength * rng.random_range(0.2..1.0);
        let noise = (0..noise_w * noise_h)
            .map(|_| {
                [
                    rng.random_range(-na..=na),
                    rng.random_range(-na..=na),
                    rng.random_range(-na..=na),
                ]
            })
            .collect();
        Texture {
            base,
            waves,
            noise,
            noise_w,
            cell,
        }
    }

    fn at(&self, x: f32, y: f32) -> [f32; 3] {
        let mut c = self.base;
        for w in &self.waves {
            let s = (w.kx * x + w.ky * y + w.phase).sin();
            let s = if w.stripe { s.signum() } else { s };
            for k in 0..3 {
                c[k] += w.amp[k] * s;
            }
        }
        let gx = ((x + 8.0) / self.cell).max(0.0);
        let gy = (y / self.cell).max(0.0);
        let (ix, iy) = (gx as usize, gy as usize);
        let (fx, fy) = (gx - ix as f32, gy - iy as f32);
        let rows = self.noise.len() / self.noise_w;
        let at = |i: usize, j: usize| {
            self.noise[j.min(rows - 1) * self.noise_w + i.min(self.noise_w - 1)]
        };
        let (a, b, cc, d) = (
            at(ix, iy),
            at(ix + 1, iy),
            at(ix, iy + 1),
            at(ix + 1, iy + 1),
        );
        for k in 0..3 {
            let top = a[k] + (b[k] - a[k]) * fx;
            let bot = cc[k] + (d[k] - cc[k]) * fx;
            c[k] += top + (bot - top) * fy;
        }
        c
    }
}

struct Layer {
    a: f32,
    b: f32,
    c: f32,
    shape: Shape,
    texture: Texture,
}

impl Layer {
    fn d(&self, x: f32, y: f32) -> f32 {
        self.a + self.b * x + self.c * y
    }
}

/// How the scenes are drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SynthParams {
    /// Largest disparity, px (disparities lie in about [1, `max_disp`]).
    pub max_disp: f32,
    /// Share of the layers that are nearly textureless (texture amplitude below 6 grey levels).
    pub textureless: f32,
    /// Share of the scenes with a ground plane: the rows below a horizon (30–70 % of the height)
    /// form a plane whose disparity grows from the background's at the horizon to 50–100 % of
    /// `max_disp` at the bottom row, up to about 0.4 px of disparity per row, like a road seen by
    /// a car's camera. 0 draws no random number for it (older recipes stay draw-for-draw).
    pub ground: f32,
}

/// Renders a `w`×`h` pair (see [`SynthParams`]).
pub fn render(w: usize, h: usize, params: &SynthParams, rng: &mut impl Rng) -> SynthScene {
    let SynthParams {
        max_disp,
        textureless,
        ground,
    } = *params;
    let (wf, hf) = (w as f32, h as f32);
    let mut layers = Vec::new();
    // The background: a gently slanted plane behind everything.
    let d0 = rng.random_range(1.0..max_disp * 0.3);
    layers.push(Layer {
        a: d0,
        b: rng.random_range(-0.3..0.3) * d0 / wf,
        c: rng.random_range(0.0..0.5) * d0 / hf,
        shape: Shape::All,
        texture: Texture::random(rng, w, h, textureless),
    });
    if ground > 0.0 && rng.random::<f32>() < ground {
        let horizon = rng.random_range(0.3..0.7) * hf;
        // The background's disparity where the ground meets it, at the image's centre column.
        let at_horizon = layers[0].d(wf / 2.0, horizon);
        let bottom = rng.random_range(0.5..1.0) * max_disp;
        let c = (bottom - at_horizon).max(0.0) / (hf - horizon);
        layers.push(Layer {
            a: at_horizon - c * horizon,
            b: 0.0,
            c,
            shape: Shape::Below { y: horizon },
            texture: Texture::random(rng, w, h, textureless),
        });
    }
    for _ in 0..rng.random_range(2..7) {
        let cx = rng.random_range(0.0..wf);
        let cy = rng.random_range(0.0..hf);
        let size = rng.random_range(0.08..0.4) * wf.min(hf);
        let aspect: f32 = rng.random_range(0.4..2.5);
        let th: f32 = rng.random_range(0.0..std::f32::consts::PI);
        let (cos, sin) = (th.cos(), th.sin());
        // Half-axes of the ellipse, or half-sides of the rectangle.
        let (ax, ay) = (size * aspect.sqrt(), size / aspect.sqrt());
        let shape = if rng.random::<bool>() {
            Shape::Ellipse {
                cx,
                cy,
                rx: ax,
                ry: ay,
                cos,
                sin,
            }
        } else {
            Shape::Rect {
                cx,
                cy,
                hx: ax,
                hy: ay,
                cos,
                sin,
            }
        };
        let dc = rng.random_range(d0 + 1.0..max_disp);
        // Slants of up to ±0.15 px of disparity per px (|b| < 1 keeps x_l unique).
        let b = rng.random_range(-0.15..0.15);
        let c = rng.random_range(-0.15..0.15);
        layers.push(Layer {
            a: dc - b * cx - c * cy,
            b,
            c,
            shape,
            texture: Texture::random(rng, w, h, textureless),
        });
    }
    let noise = Normal::new(0.0f32, 2.0).unwrap_or_else(|_| unreachable!("σ = 2 is valid"));
    let mut left = RgbImage::new(w as u32, h as u32);
    let mut right = RgbImage::new(w as u32, h as u32);
    let mut disparity = Map::filled(w, h, 0.0);
    let to_px = |c: [f32; 3], rng: &mut dyn rand::RngCore| {
        let mut p = [0u8; 3];
        for k in 0..3 {
            p[k] = (c[k] + noise.sample(rng)).round().clamp(0.0, 255.0) as u8;
        }
        Rgb(p)
    };
    for y in 0..h {
        let yf = y as f32 + 0.5;
        for x in 0..w {
            let xf = x as f32 + 0.5;
            // Left: the nearest layer covering the pixel.
            let mut best: Option<(f32, &Layer)> = None;
            for l in &layers {
                let d = l.d(xf, yf);
                if l.shape.contains(xf, yf) && best.is_none_or(|(bd, _)| d > bd) {
                    best = Some((d, l));
                }
            }
            if let Some((d, l)) = best {
                disparity.set(x, y, d);
                left.put_pixel(x as u32, y as u32, to_px(l.texture.at(xf, yf), rng));
            }
            // Right: each layer's point that lands on x_r, the nearest one.
            let mut best: Option<(f32, f32, &Layer)> = None;
            for l in &layers {
                let xl = (xf + l.a + l.c * yf) / (1.0 - l.b);
                let d = l.d(xl, yf);
                if l.shape.contains(xl, yf) && best.is_none_or(|(bd, _, _)| d > bd) {
                    best = Some((d, xl, l));
                }
            }
            if let Some((_, xl, l)) = best {
                right.put_pixel(x as u32, y as u32, to_px(l.texture.at(xl, yf), rng));
            }
        }
    }
    SynthScene {
        left,
        right,
        disparity,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn the_pair_is_consistent_with_its_disparity() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let params = SynthParams {
            max_disp: 20.0,
            textureless: 0.25,
            ground: 0.0,
        };
        let s = render(96, 64, &params, &mut rng);
        assert!(s.disparity.data.iter().all(|d| (0.5..=25.0).contains(d)));
        // Where the warped pixel lands on the same surface, left and right colours agree up to
        // the image noise (σ = 2 each) for most pixels.
        let (mut close, mut n) = (0, 0);
        for y in 0..64 {
            for x in 0..96 {
                let d = s.disparity.get(x, y);
                let xr = x as f32 - d;
                if xr < 1.0 {
                    continue;
                }
                let xr = xr.round() as u32;
                let a = s.left.get_pixel(x as u32, y as u32);
                let b = s.right.get_pixel(xr, y as u32);
                let diff = (0..3)
                    .map(|k| (a[k] as i32 - b[k] as i32).abs())
                    .max()
                    .unwrap_or(0);
                n += 1;
                close += (diff < 40) as usize;
            }
        }
        assert!(close as f64 > 0.7 * n as f64, "{close} of {n}");
    }

    #[test]
    fn a_ground_plane_slants_down_the_rows() {
        let params = SynthParams {
            max_disp: 24.0,
            textureless: 0.1,
            ground: 1.0,
        };
        // Per seed: the share of bottom-row pixels where the disparity grows by 0.08–0.6 px per
        // row, the same over three rows (a plane, not an object edge).
        let shares: Vec<f64> = (0..5)
            .map(|seed| {
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
                let s = render(192, 144, &params, &mut rng);
                let d = |x: usize, y: usize| s.disparity.get(x, y);
                let ramp = (0..192)
                    .filter(|&x| {
                        let (g1, g2) = (d(x, 143) - d(x, 142), d(x, 142) - d(x, 141));
                        (0.08..0.6).contains(&g1) && (g1 - g2).abs() < 1e-3
                    })
                    .count();
                ramp as f64 / 192.0
            })
            .collect();
        assert!(
            shares.iter().filter(|&&s| s > 0.3).count() >= 4,
            "ramp shares {shares:?}"
        );
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let s = render(96, 64, &params, &mut rng);
        assert!(s.disparity.data.iter().all(|d| (0.5..=25.0).contains(d)));
    }
}
