//! A k×k "same" convolution on channels-last tensors as a candle custom op, with its two
//! gradients, for training.
//!
//! Why not candle's `conv2d`: on the CPU its input gradient is a direct-loop
//! `conv_transpose2d` and its kernel gradient a convolution with a P×P kernel; an im2col
//! formulation from candle ops instead spent most of its time in strided copies (`cat` on the
//! last axis). Measured on this machine, both took ≥ 1 s per b8 training step of 256 patches.
//! These loops are plain multiply-adds over the output channels, parallel over the batch.

use candle_core::{CpuStorage, CustomOp2, Layout, Shape, Tensor};
use rayon::prelude::*;

use super::arch::ConvShape;
use super::onnx::Weights;
use crate::{Error, Result};

fn slice<'a>(s: &'a CpuStorage, l: &Layout) -> candle_core::Result<&'a [f32]> {
    let CpuStorage::F32(v) = s else {
        candle_core::bail!("conv: f32 only")
    };
    let Some((a, b)) = l.contiguous_offsets() else {
        candle_core::bail!("conv: contiguous inputs only")
    };
    Ok(&v[a..b])
}

/// y[n, y, x, :] = Σ_{dy, dx, c} in[n, y + dy − r, x + dx − r, c] · w[(dy·k + dx)·C + c, :].
pub struct Conv {
    pub k: usize,
}

struct Dims {
    n: usize,
    h: usize,
    w: usize,
    ci: usize,
}

fn dims(lx: &Layout) -> candle_core::Result<Dims> {
    let (n, h, w, ci) = lx.shape().dims4()?;
    Ok(Dims { n, h, w, ci })
}

/// Calls `f(dy, dx, yy, xx)` for every tap of output pixel (y, x) that falls inside.
#[inline]
fn taps(k: usize, d: &Dims, y: usize, x: usize, mut f: impl FnMut(usize, usize, usize, usize)) {
    let r = (k / 2) as isize;
    for dy in 0..k {
        let yy = y as isize + dy as isize - r;
        if yy < 0 || yy >= d.h as isize {
            continue;
        }
        for dx in 0..k {
            let xx = x as isize + dx as isize - r;
            if xx >= 0 && xx < d.w as isize {
                f(dy, dx, yy as usize, xx as usize);
            }
        }
    }
}

impl CustomOp2 for Conv {
    fn name(&self) -> &'static str {
        "superdense-conv-nhwc"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (x, wt) = (slice(s1, l1)?, slice(s2, l2)?);
        let (rows, co) = l2.shape().dims2()?;
        let d = dims(l1)?;
        if rows != self.k * self.k * d.ci {
            candle_core::bail!(
                "conv: weight has {rows} rows, needs {}",
                self.k * self.k * d.ci
            );
        }
        let k = self.k;
        let img = d.h * d.w;
        let mut out = vec![0f32; d.n * img * co];
        out.par_chunks_mut(img * co).enumerate().for_each(|(n, o)| {
            let xn = &x[n * img * d.ci..(n + 1) * img * d.ci];
            for y in 0..d.h {
                for xq in 0..d.w {
                    let op = &mut o[(y * d.w + xq) * co..][..co];
                    taps(k, &d, y, xq, |dy, dx, yy, xx| {
                        let xin = &xn[(yy * d.w + xx) * d.ci..][..d.ci];
                        let wbase = (dy * k + dx) * d.ci;
                        for (c, &v) in xin.iter().enumerate() {
                            let wr = &wt[(wbase + c) * co..][..co];
                            for (a, &b) in op.iter_mut().zip(wr) {
                                *a += v * b;
                            }
                        }
                    });
                }
            }
        });
        Ok((CpuStorage::F32(out), Shape::from((d.n, d.h, d.w, co))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        _res: &Tensor,
        g: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let g = g.contiguous()?;
        let gx = g.apply_op2_no_bwd(w, &ConvGradInput { k: self.k })?;
        let gw = x.apply_op2_no_bwd(&g, &ConvGradWeight { k: self.k })?;
        Ok((Some(gx), Some(gw)))
    }
}

/// ∂L/∂in from ∂L/∂y (`s1`, [N, H, W, Co]) and the weight (`s2`).
struct ConvGradInput {
    k: usize,
}

impl CustomOp2 for ConvGradInput {
    fn name(&self) -> &'static str {
        "superdense-conv-nhwc-grad-input"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (g, wt) = (slice(s1, l1)?, slice(s2, l2)?);
        let (rows, co) = l2.shape().dims2()?;
        let k = self.k;
        let ci = rows / (k * k);
        let (n, h, w, gco) = l1.shape().dims4()?;
        if gco != co {
            candle_core::bail!("conv grad: {gco} output channels, weight has {co}");
        }
        let d = Dims { n, h, w, ci };
        let img = h * w;
        let mut out = vec![0f32; n * img * ci];
        out.par_chunks_mut(img * ci).enumerate().for_each(|(n, o)| {
            let gn = &g[n * img * co..(n + 1) * img * co];
            for y in 0..d.h {
                for xq in 0..d.w {
                    let gp = &gn[(y * d.w + xq) * co..][..co];
                    taps(k, &d, y, xq, |dy, dx, yy, xx| {
                        let op = &mut o[(yy * d.w + xx) * ci..][..ci];
                        let wbase = (dy * k + dx) * ci;
                        for (c, a) in op.iter_mut().enumerate() {
                            let wr = &wt[(wbase + c) * co..][..co];
                            *a += wr.iter().zip(gp).map(|(p, q)| p * q).sum::<f32>();
                        }
                    });
                }
            }
        });
        Ok((CpuStorage::F32(out), Shape::from((n, h, w, ci))))
    }
}

/// ∂L/∂w from the input (`s1`) and ∂L/∂y (`s2`).
struct ConvGradWeight {
    k: usize,
}

impl CustomOp2 for ConvGradWeight {
    fn name(&self) -> &'static str {
        "superdense-conv-nhwc-grad-weight"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (x, g) = (slice(s1, l1)?, slice(s2, l2)?);
        let (_, _, _, co) = l2.shape().dims4()?;
        let d = dims(l1)?;
        let k = self.k;
        let rows = k * k * d.ci;
        let img = d.h * d.w;
        let gw = (0..d.n)
            .into_par_iter()
            .fold(
                || vec![0f32; rows * co],
                |mut acc, n| {
                    let xn = &x[n * img * d.ci..(n + 1) * img * d.ci];
                    let gn = &g[n * img * co..(n + 1) * img * co];
                    for y in 0..d.h {
                        for xq in 0..d.w {
                            let gp = &gn[(y * d.w + xq) * co..][..co];
                            taps(k, &d, y, xq, |dy, dx, yy, xx| {
                                let xin = &xn[(yy * d.w + xx) * d.ci..][..d.ci];
                                let wbase = (dy * k + dx) * d.ci;
                                for (c, &v) in xin.iter().enumerate() {
                                    let ar = &mut acc[(wbase + c) * co..][..co];
                                    for (a, &q) in ar.iter_mut().zip(gp) {
                                        *a += v * q;
                                    }
                                }
                            });
                        }
                    }
                    acc
                },
            )
            .reduce(
                || vec![0f32; rows * co],
                |mut a, b| {
                    for (p, q) in a.iter_mut().zip(&b) {
                        *p += q;
                    }
                    a
                },
            );
        Ok((CpuStorage::F32(gw), Shape::from((rows, co))))
    }
}

/// One convolution's parameters as training holds them: `w` is the im2col matrix
/// [k·k·C_in, C_out] (row (dy·k + dx)·C_in + c), `b` is [1, C_out]. The U-Net and the points
/// model's encoder are both made of these.
pub struct ConvLayer {
    pub shape: ConvShape,
    pub w: candle_core::Var,
    pub b: candle_core::Var,
}

/// The one layout map between a convolution's ONNX weight (OIHW) and its im2col matrix: every
/// (OIHW index, im2col index) pair.
fn oihw_to_im2col(s: ConvShape) -> impl Iterator<Item = (usize, usize)> {
    let (k, cin, cout) = (s.kernel, s.in_ch, s.out_ch);
    (0..cout).flat_map(move |o| {
        (0..cin).flat_map(move |ci| {
            (0..k * k).map(move |t| {
                let (dy, dx) = (t / k, t % k);
                let r = (dy * k + dx) * cin + ci;
                (((o * cin + ci) * k + dy) * k + dx, r * cout + o)
            })
        })
    })
}

impl ConvLayer {
    /// Seeded weights, uniform in ±1/√fan_in (PyTorch's default for conv layers): the weight
    /// first, then the bias, from `rng`.
    pub fn seeded(shape: ConvShape, rng: &mut impl rand::Rng) -> candle_core::Result<ConvLayer> {
        let fan_in = shape.in_ch * shape.kernel * shape.kernel;
        let bound = 1.0 / (fan_in as f32).sqrt();
        let dev = candle_core::Device::Cpu;
        let mut draw = |n: usize, dims: (usize, usize)| -> candle_core::Result<candle_core::Var> {
            let vals: Vec<f32> = (0..n).map(|_| rng.random_range(-bound..bound)).collect();
            candle_core::Var::from_tensor(&Tensor::from_vec(vals, dims, &dev)?)
        };
        let w = draw(fan_in * shape.out_ch, (fan_in, shape.out_ch))?;
        let b = draw(shape.out_ch, (1, shape.out_ch))?;
        Ok(ConvLayer { shape, w, b })
    }

    /// From ONNX tensors: `oihw` [C_out, C_in, k, k] and `bias` [C_out].
    pub fn from_onnx(
        shape: ConvShape,
        oihw: &[f32],
        bias: &[f32],
    ) -> Option<candle_core::Result<ConvLayer>> {
        let (k, cin, cout) = (shape.kernel, shape.in_ch, shape.out_ch);
        if oihw.len() != cout * cin * k * k || bias.len() != cout {
            return None;
        }
        let mut wm = vec![0f32; cout * cin * k * k];
        for (i, j) in oihw_to_im2col(shape) {
            wm[j] = oihw[i];
        }
        let dev = candle_core::Device::Cpu;
        let var = |v: Vec<f32>, dims: (usize, usize)| {
            candle_core::Var::from_tensor(&Tensor::from_vec(v, dims, &dev)?)
        };
        Some((|| {
            Ok(ConvLayer {
                shape,
                w: var(wm, (k * k * cin, cout))?,
                b: var(bias.to_vec(), (1, cout))?,
            })
        })())
    }

    /// As ONNX tensors: (OIHW weight, bias).
    pub fn to_onnx(&self) -> candle_core::Result<(Vec<f32>, Vec<f32>)> {
        let s = self.shape;
        let wm = self.w.as_tensor().flatten_all()?.to_vec1::<f32>()?;
        let mut oihw = vec![0f32; s.out_ch * s.in_ch * s.kernel * s.kernel];
        for (i, j) in oihw_to_im2col(s) {
            oihw[i] = wm[j];
        }
        Ok((oihw, self.b.as_tensor().flatten_all()?.to_vec1::<f32>()?))
    }

    /// `x` [N, H, W, C_in] → [N, H, W, C_out] ("same" padding with zeros), bias added.
    pub fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let (n, h, w, _) = x.dims4()?;
        let y = x.contiguous()?.apply_op2(
            self.w.as_tensor(),
            Conv {
                k: self.shape.kernel,
            },
        )?;
        // The bias as a product with a column of ones: candle's broadcast add splits its work
        // in pieces of C_out values, which took a quarter of a step's time here.
        let ones = Tensor::ones((n * h * w, 1), candle_core::DType::F32, x.device())?;
        let b = ones.matmul(self.b.as_tensor())?;
        y + b.reshape((n, h, w, self.shape.out_ch))?
    }
}

/// A candle error as the library's (training failed inside candle).
pub(super) fn ce(e: candle_core::Error) -> Error {
    Error::internal("training (candle)", e)
}

/// Convolutions as named ONNX tensors.
pub(super) fn conv_weights(convs: &[ConvLayer]) -> Result<Weights> {
    let mut out = Weights::new();
    for c in convs {
        let s = c.shape;
        let (oihw, b) = c.to_onnx().map_err(ce)?;
        out.insert(
            format!("{}.weight", s.name),
            (vec![s.out_ch, s.in_ch, s.kernel, s.kernel], oihw),
        );
        out.insert(format!("{}.bias", s.name), (vec![s.out_ch], b));
    }
    Ok(out)
}

/// The convolutions of `shapes` holding `weights` (as [`conv_weights`] gives them, or a model
/// file's); `net` names the network in errors.
pub(super) fn convs_from_weights(
    shapes: &[super::arch::ConvShape],
    weights: &Weights,
    net: &str,
) -> Result<Vec<ConvLayer>> {
    shapes
        .iter()
        .map(|&shape| {
            let get = |key: String| {
                weights
                    .get(&key)
                    .ok_or_else(|| Error::input("model weights", format!("{key} is missing")))
            };
            let (_, oihw) = get(format!("{}.weight", shape.name))?;
            let (_, bias) = get(format!("{}.bias", shape.name))?;
            ConvLayer::from_onnx(shape, oihw, bias)
                .ok_or_else(|| {
                    Error::input(
                        "model weights",
                        format!("{} does not have {net}'s shape", shape.name),
                    )
                })?
                .map_err(ce)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    fn rand(n: usize, seed: u32) -> Vec<f32> {
        (0..n)
            .map(|i| {
                let v = (i as u32).wrapping_mul(2654435761).wrapping_add(seed * 97);
                ((v >> 8) % 1000) as f32 / 500.0 - 1.0
            })
            .collect()
    }

    #[test]
    fn forward_matches_candle_and_gradients_match_finite_differences() {
        let dev = Device::Cpu;
        let (n, h, w, ci, co, k) = (2, 5, 4, 3, 4, 3);
        let x = Var::from_vec(rand(n * h * w * ci, 1), (n, h, w, ci), &dev).unwrap();
        let wt = Var::from_vec(rand(k * k * ci * co, 2), (k * k * ci, co), &dev).unwrap();
        let y = x.as_tensor().apply_op2(wt.as_tensor(), Conv { k }).unwrap();
        // Against candle's own conv2d (NCHW, OIHW).
        let oihw = wt
            .as_tensor()
            .reshape((k, k, ci, co))
            .unwrap()
            .permute((3, 2, 0, 1))
            .unwrap();
        let want = x
            .as_tensor()
            .permute((0, 3, 1, 2))
            .unwrap()
            .conv2d(&oihw, 1, 1, 1, 1)
            .unwrap()
            .permute((0, 2, 3, 1))
            .unwrap();
        let diff = (&y - &want).unwrap().abs().unwrap().max_all().unwrap();
        assert!(diff.to_scalar::<f32>().unwrap() < 1e-5);
        // L = Σ y · m with a fixed m: dL/dθ by backprop vs central differences.
        let m = Tensor::from_vec(rand(n * h * w * co, 3), (n, h, w, co), &dev).unwrap();
        let loss = |xt: &Tensor, wv: &Tensor| -> f32 {
            (xt.apply_op2(wv, Conv { k }).unwrap() * &m)
                .unwrap()
                .sum_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap()
        };
        let l = (y * &m).unwrap().sum_all().unwrap();
        let grads = l.backward().unwrap();
        for (var, idx) in [(&x, 17usize), (&x, 40), (&wt, 5), (&wt, 100)] {
            let g = grads.get(var.as_tensor()).unwrap().flatten_all().unwrap();
            let g = g.to_vec1::<f32>().unwrap()[idx];
            let base = var
                .as_tensor()
                .flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap();
            let eps = 1e-2;
            let at = |delta: f32| {
                let mut v = base.clone();
                v[idx] += delta;
                let t = Tensor::from_vec(v, var.as_tensor().shape(), &dev).unwrap();
                if std::ptr::eq(var, &x) {
                    loss(&t, wt.as_tensor())
                } else {
                    loss(x.as_tensor(), &t)
                }
            };
            let fd = (at(eps) - at(-eps)) / (2.0 * eps);
            assert!(
                (fd - g).abs() < 1e-2 * (1.0 + g.abs()),
                "{idx}: {g} vs {fd}"
            );
        }
    }
}
