//! The points model ([`EncHead`], contract 2) in candle, for training: the encoder over a crop of
//! the image (or all of it), then every patch pixel's confidence from gathered rows, the same
//! arithmetic as the ONNX graph of [`super::onnx::points_model_bytes`] (parity-tested).

use candle_core::{Device, Tensor, Var};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::arch::{patch_offsets, EncHead, ENCODER_RADIUS};
use super::conv::{ce, conv_weights, convs_from_weights, ConvLayer};
use super::onnx::Weights;
use crate::model::{image_input, InputSpec, Rect, SparseLookup};
use crate::signal::{SparsePoint, SparseSignal};
use crate::{Error, Result};

/// The head's scalars as trained: θ_α, θ_β (α = softplus θ_α, β = softplus θ_β, so both stay
/// ≥ 0), w_r, b, and w_n with the nearer-point term.
pub struct PointsNet {
    pub arch: EncHead,
    convs: Vec<ConvLayer>,
    head: Var,
}

/// The start of the head: α = 10 (the logratio scale of the patch models), β = 1,
/// w_r = −1, b = 2, and w_n = −1 (as w_r: a point 8 px nearer than the centre counts as the
/// centre being 8 px further).
const HEAD_INIT: [f32; 5] = [10.0, 1.0, -1.0, 2.0, -1.0];

fn softplus_inv(v: f32) -> f32 {
    // ln(e^v − 1), written to stay finite for small and large v.
    if v > 20.0 {
        v
    } else {
        v.exp_m1().max(1e-12).ln()
    }
}

fn softplus(t: &Tensor) -> candle_core::Result<Tensor> {
    (t.exp()? + 1.0)?.log()
}

impl PointsNet {
    /// Seeded encoder weights (as the patch model's), the head at [`HEAD_INIT`].
    pub fn seeded(arch: EncHead, seed: u64) -> Result<PointsNet> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let convs = arch
            .convs()
            .into_iter()
            .map(|s| ConvLayer::seeded(s, &mut rng))
            .collect::<candle_core::Result<Vec<_>>>()
            .map_err(ce)?;
        Self::with_head(arch, convs, &HEAD_INIT[..arch.head_scalars()])
    }

    fn with_head(arch: EncHead, convs: Vec<ConvLayer>, s: &[f32]) -> Result<PointsNet> {
        let mut theta = vec![softplus_inv(s[0]), softplus_inv(s[1])];
        theta.extend_from_slice(&s[2..]);
        let n = theta.len();
        let t = Tensor::from_vec(theta, n, &Device::Cpu).map_err(ce)?;
        Ok(PointsNet {
            arch,
            convs,
            head: Var::from_tensor(&t).map_err(ce)?,
        })
    }

    /// A network holding `weights` (a model file's, or [`PointsNet::weights`]).
    pub fn from_weights(arch: EncHead, weights: &Weights) -> Result<PointsNet> {
        let convs = convs_from_weights(&arch.convs(), weights, &arch.name())?;
        let n = arch.head_scalars();
        let s = match weights.get("head.scalars") {
            Some((d, v)) if *d == vec![n] && v.len() == n => v.clone(),
            _ => {
                return Err(Error::input(
                    "model weights",
                    format!("head.scalars is missing or not [{n}]"),
                ))
            }
        };
        if !(s[0] >= 0.0 && s[1] >= 0.0) {
            return Err(Error::input(
                "model weights",
                format!(
                    "head.scalars: α and β must be ≥ 0, got {} and {}",
                    s[0], s[1]
                ),
            ));
        }
        Self::with_head(arch, convs, &s)
    }

    pub fn vars(&self) -> Vec<Var> {
        let mut v: Vec<Var> = self
            .convs
            .iter()
            .flat_map(|c| [c.w.clone(), c.b.clone()])
            .collect();
        v.push(self.head.clone());
        v
    }

    /// The head's scalars as the model file holds them: α, β, w_r, b (, w_n).
    fn scalars(&self) -> candle_core::Result<Tensor> {
        let t = self.head.as_tensor();
        let rest = self.arch.head_scalars() - 2;
        Tensor::cat(
            &[&softplus(&t.narrow(0, 0, 2)?)?, &t.narrow(0, 2, rest)?],
            0,
        )
    }

    /// The parameters as named ONNX tensors.
    pub fn weights(&self) -> Result<Weights> {
        let mut w = conv_weights(&self.convs)?;
        let s = self
            .scalars()
            .and_then(|s| s.to_vec1::<f32>())
            .map_err(ce)?;
        w.insert("head.scalars".into(), (vec![s.len()], s));
        Ok(w)
    }

    /// The confidence of every patch pixel of every point of `centres`: [N·P²], point-major,
    /// pixels row-major (the contract's placement). The encoder runs on `around` grown by the
    /// reach of a patch, its halfway pixels and the encoder itself (the whole image when
    /// `None`), so every feature read is the one a whole-image pass gives.
    pub fn confidences(
        &self,
        spec: &InputSpec,
        patch: usize,
        image: &image::RgbImage,
        signal: &SparseSignal,
        centres: &[SparsePoint],
        around: Option<Rect>,
    ) -> candle_core::Result<Tensor> {
        let dev = Device::Cpu;
        let (w, h) = (signal.width, signal.height);
        let rect = match around {
            None => Rect { x0: 0, y0: 0, w, h },
            Some(r) => {
                let grow = patch + ENCODER_RADIUS + 1;
                let (x0, y0) = (r.x0.saturating_sub(grow), r.y0.saturating_sub(grow));
                let (x1, y1) = ((r.x0 + r.w + grow).min(w), (r.y0 + r.h + grow).min(h));
                Rect {
                    x0,
                    y0,
                    w: x1 - x0,
                    h: y1 - y0,
                }
            }
        };
        let hw = rect.w * rect.h;
        let input = image_input(spec, image, signal, &SparseLookup::new(signal), rect);
        // Channels r, g, b (NHWC for the convolutions) and ln|n| (a constant of the scene).
        let mut rgb = vec![0f32; hw * 3];
        for q in 0..hw {
            for c in 0..3 {
                rgb[q * 3 + c] = input[c * hw + q];
            }
        }
        let ln_n: Vec<f32> = input[3 * hw..4 * hw]
            .iter()
            .map(|v| v.abs().max(1e-6).ln())
            .collect();
        // δ, the distance to the nearest point (channel 4 with the nearer-point term).
        let delta = if self.arch.relative {
            &input[4 * hw..5 * hw]
        } else {
            &[][..]
        };
        let mut x = Tensor::from_vec(rgb, (1, rect.h, rect.w, 3), &dev)?;
        for (i, c) in self.convs.iter().enumerate() {
            x = c.forward(&x)?;
            if i + 1 < self.convs.len() {
                x = x.relu()?;
            }
        }
        let f = x.reshape((hw, self.arch.features))?;
        // Rows of the crop: image coordinates clamped to the image (the graph's edge padding).
        let row = |px: i64, py: i64| -> u32 {
            let xc = px.clamp(0, w as i64 - 1) as usize - rect.x0;
            let yc = py.clamp(0, h as i64 - 1) as usize - rect.y0;
            (yc * rect.w + xc) as u32
        };
        let off = patch_offsets(patch);
        let half = (patch / 2) as f32;
        let m = centres.len() * off.len();
        let (mut ip, mut im, mut ic) = (
            Vec::with_capacity(m),
            Vec::with_capacity(m),
            Vec::with_capacity(m),
        );
        let (mut dn_p, mut dn_m, mut radius) = (
            Vec::with_capacity(m),
            Vec::with_capacity(m),
            Vec::with_capacity(m),
        );
        let mut nearer = Vec::with_capacity(if self.arch.relative { m } else { 0 });
        for c in centres {
            let (cx, cy) = (c.x as i64, c.y as i64);
            let rc = row(cx, cy);
            for o in &off {
                let rp = row(cx + o[0], cy + o[1]);
                let rm = row(cx + o[2], cy + o[3]);
                ip.push(rp);
                im.push(rm);
                ic.push(rc);
                let lc = ln_n[rc as usize];
                dn_p.push((ln_n[rp as usize] - lc).abs());
                dn_m.push((ln_n[rm as usize] - lc).abs());
                let r = ((o[0] * o[0] + o[1] * o[1]) as f32).sqrt();
                radius.push(r / half);
                if let Some(d) = delta.get(rp as usize) {
                    nearer.push((r - d) / half);
                }
            }
        }
        let idx = |v: Vec<u32>| Tensor::from_vec(v, m, &dev);
        let col = |v: Vec<f32>| Tensor::from_vec(v, m, &dev);
        let fc = f.index_select(&idx(ic)?, 0)?;
        let l1 = |rows: Vec<u32>| -> candle_core::Result<Tensor> {
            (f.index_select(&idx(rows)?, 0)? - &fc)?.abs()?.sum(1)
        };
        let s = self.scalars()?;
        let at = |i: usize| s.narrow(0, i, 1);
        let (alpha, beta, w_r, b) = (at(0)?, at(1)?, at(2)?, at(3)?);
        let l1p = (l1(ip)? + col(dn_p)?.broadcast_mul(&alpha)?)?;
        let l1m = (l1(im)? + col(dn_m)?.broadcast_mul(&alpha)?)?;
        let mut logit = ((col(radius)?.broadcast_mul(&w_r)?.broadcast_add(&b)? - l1p)?
            - l1m.broadcast_mul(&beta)?)?;
        if self.arch.relative {
            logit = (logit + col(nearer)?.broadcast_mul(&at(4)?)?)?;
        }
        candle_nn::ops::sigmoid(&logit)
    }

    /// [`PointsNet::confidences`] on the whole image, as plain numbers (validation, parity).
    pub fn values(
        &self,
        spec: &InputSpec,
        patch: usize,
        image: &image::RgbImage,
        signal: &SparseSignal,
        centres: &[SparsePoint],
    ) -> Result<Vec<f32>> {
        self.confidences(spec, patch, image, signal, centres, None)
            .and_then(|t| t.to_vec1::<f32>())
            .map_err(ce)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_head_scalars_round_trip_and_stay_non_negative() {
        let arch = EncHead {
            features: 3,
            relative: false,
        };
        let net = PointsNet::seeded(arch, 1).unwrap();
        let w = net.weights().unwrap();
        let s = &w["head.scalars"].1;
        for (a, b) in s.iter().zip(HEAD_INIT) {
            assert!((a - b).abs() < 1e-4, "{s:?}");
        }
        let back = PointsNet::from_weights(arch, &w)
            .unwrap()
            .weights()
            .unwrap();
        for (k, (_, v)) in &w {
            for (a, b) in v.iter().zip(&back[k].1) {
                assert!((a - b).abs() < 1e-4, "{k}");
            }
        }
        let mut neg = w.clone();
        neg.insert("head.scalars".into(), (vec![4], vec![-1.0, 1.0, 0.0, 0.0]));
        assert!(PointsNet::from_weights(arch, &neg).is_err());
    }

    #[test]
    fn a_crop_gives_the_whole_image_s_confidences() {
        use rand::Rng;
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let (w, h) = (60usize, 44usize);
        let img = image::RgbImage::from_fn(w as u32, h as u32, |_, _| {
            image::Rgb([rng.random(), rng.random(), rng.random()])
        });
        let points: Vec<SparsePoint> = (0..80)
            .map(|_| SparsePoint {
                x: rng.random_range(0..w as u32),
                y: rng.random_range(0..h as u32),
                value: rng.random_range(5.0..50.0),
            })
            .collect();
        let signal = SparseSignal {
            width: w,
            height: h,
            points,
            source: "t".into(),
        };
        let spec = InputSpec {
            channels: crate::model::POINTS_REL_CHANNELS.to_vec(),
            ..InputSpec::default()
        };
        let net = PointsNet::seeded(
            EncHead {
                features: 4,
                relative: true,
            },
            3,
        )
        .unwrap();
        let patch = 8;
        let win = Rect {
            x0: 20,
            y0: 15,
            w: 12,
            h: 10,
        };
        // Points whose patch reaches the window, one of them at the image's corner.
        let centres: Vec<SparsePoint> = signal
            .points
            .iter()
            .filter(|p| {
                let (x, y) = (p.x as usize, p.y as usize);
                x + patch / 2 >= win.x0
                    && x < win.x0 + win.w + patch / 2
                    && y + patch / 2 >= win.y0
                    && y < win.y0 + win.h + patch / 2
            })
            .copied()
            .collect();
        assert!(centres.len() > 3);
        let whole = net.values(&spec, patch, &img, &signal, &centres).unwrap();
        let crop = net
            .confidences(&spec, patch, &img, &signal, &centres, Some(win))
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let max = whole
            .iter()
            .zip(&crop)
            .map(|(a, b)| (a - b).abs())
            .fold(0f32, f32::max);
        assert!(max < 1e-5, "{max}");
        assert!(whole.iter().all(|c| (0.0..=1.0).contains(c)));
    }
}
