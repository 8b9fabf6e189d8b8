//! The network being trained: the U-Net or the points model as candle variables, made from a
//! seed or from an ONNX model's weights, and its forward pass.

use candle_core::Var;
use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::batch::Batch;
use super::config::{init_bytes, TrainConfig};
use super::samples::Window;
use crate::learn::arch::Arch;
use crate::learn::conv::{ce, conv_weights, convs_from_weights, ConvLayer};
use crate::learn::onnx::Weights;
use crate::model::{extract_patches, InputSpec, SparseLookup};
use crate::signal::{SparsePoint, SparseSignal};
use crate::Result;
use image::RgbImage;

/// The network of [`Arch`] in candle, channels-last (NHWC), its convolutions the custom op of
/// [`super::conv`].
pub struct Net {
    pub(crate) arch: Arch,
    pub(crate) convs: Vec<ConvLayer>,
}

impl Net {
    pub fn arch(&self) -> Arch {
        self.arch
    }

    fn vars(&self) -> Vec<Var> {
        self.convs
            .iter()
            .flat_map(|c| [c.w.clone(), c.b.clone()])
            .collect()
    }

    fn conv(&self, i: usize, x: &Tensor) -> candle_core::Result<Tensor> {
        self.convs[i].forward(x)
    }

    /// `x`: [N, P, P, C] → confidence [N, P, P, 1].
    pub fn forward_nhwc(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let pool = |t: &Tensor| -> candle_core::Result<Tensor> {
            let (n, h, w, c) = t.dims4()?;
            t.reshape((n, h / 2, 2, w / 2, 2, c))?.max(4)?.max(2)
        };
        let up = |t: &Tensor| -> candle_core::Result<Tensor> {
            let (n, h, w, c) = t.dims4()?;
            t.reshape((n, h, 1, w, 1, c))?
                .broadcast_as((n, h, 2, w, 2, c))?
                .contiguous()?
                .reshape((n, 2 * h, 2 * w, c))
        };
        let e0 = self.conv(1, &self.conv(0, x)?.relu()?)?.relu()?;
        let e1 = pool(&e0)?;
        let e1 = self.conv(3, &self.conv(2, &e1)?.relu()?)?.relu()?;
        let m = self.conv(4, &pool(&e1)?)?.relu()?;
        let d1 = self.conv(5, &Tensor::cat(&[&up(&m)?, &e1], 3)?)?.relu()?;
        let d0 = self.conv(6, &Tensor::cat(&[&up(&d1)?, &e0], 3)?)?.relu()?;
        candle_nn::ops::sigmoid(&self.conv(7, &d0)?)
    }

    /// `x`: [N, C, P, P] (the contract's layout) → confidence [N, 1, P, P].
    pub fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        self.forward_nhwc(&x.permute((0, 2, 3, 1))?.contiguous()?)?
            .permute((0, 3, 1, 2))
    }
}

/// A network with seeded weights (uniform in ±1/√fan_in, PyTorch's default for conv layers).
pub fn init_net(arch: Arch, seed: u64) -> Result<Net> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let convs = arch
        .convs()
        .into_iter()
        .map(|shape| ConvLayer::seeded(shape, &mut rng))
        .collect::<candle_core::Result<Vec<_>>>()
        .map_err(ce)?;
    Ok(Net { arch, convs })
}

/// The parameters as named ONNX tensors (`<conv>.weight` OIHW, `<conv>.bias`).
pub fn weights_of(net: &Net) -> Result<Weights> {
    conv_weights(&net.convs)
}

/// A network holding `weights` (as [`weights_of`] gives them, or a model file's).
pub fn net_from_weights(arch: Arch, weights: &Weights) -> Result<Net> {
    let convs = convs_from_weights(&arch.convs(), weights, &arch.name())?;
    Ok(Net { arch, convs })
}

/// The network being trained: the patch U-Net or the points model.
pub enum Model {
    Patches(Net),
    Points(crate::learn::points::PointsNet),
}

impl Model {
    pub(crate) fn vars(&self) -> Vec<Var> {
        match self {
            Model::Patches(n) => n.vars(),
            Model::Points(n) => n.vars(),
        }
    }

    pub fn network(&self) -> crate::learn::onnx::Network {
        match self {
            Model::Patches(n) => crate::learn::onnx::Network::Unet(n.arch()),
            Model::Points(n) => crate::learn::onnx::Network::Points(n.arch),
        }
    }

    /// A model holding a file's weights.
    fn from_weights(net: crate::learn::onnx::Network, weights: &Weights) -> Result<Model> {
        Ok(match net {
            crate::learn::onnx::Network::Unet(a) => Model::Patches(net_from_weights(a, weights)?),
            crate::learn::onnx::Network::Points(p) => {
                Model::Points(crate::learn::points::PointsNet::from_weights(p, weights)?)
            }
        })
    }

    /// Every patch pixel's C_k for a step ([N·P²], the batch's order), with gradients.
    pub(crate) fn confidences(
        &self,
        spec: &InputSpec,
        patch: usize,
        left: &RgbImage,
        signal: &SparseSignal,
        batch: &Batch,
        region: Option<Window>,
    ) -> candle_core::Result<Tensor> {
        match self {
            Model::Patches(n) => match &batch.x {
                Some(x) => n.forward(x)?.flatten_all(),
                None => candle_core::bail!("the patch model needs the batch's patches"),
            },
            Model::Points(n) => n.confidences(
                spec,
                patch,
                left,
                signal,
                &batch.centres,
                region.map(|r| crate::model::Rect {
                    x0: r.x0,
                    y0: r.y0,
                    w: r.x1 - r.x0,
                    h: r.y1 - r.y0,
                }),
            ),
        }
    }

    /// The confidence patches of `centres` on the whole scene, as plain numbers
    /// ([N·P²], point-major).
    pub fn values(
        &self,
        spec: &InputSpec,
        patch: usize,
        left: &RgbImage,
        signal: &SparseSignal,
        centres: &[SparsePoint],
    ) -> Result<Vec<f32>> {
        match self {
            Model::Patches(n) => {
                let (c, pp) = (spec.channels.len(), patch * patch);
                let mut input = vec![0f32; centres.len() * c * pp];
                extract_patches(
                    spec,
                    patch,
                    left,
                    &SparseLookup::new(signal),
                    centres,
                    &mut input,
                );
                forward_values(n, input, [centres.len(), c, patch, patch])
            }
            Model::Points(n) => n.values(spec, patch, left, signal, centres),
        }
    }

    /// The model file.
    pub(crate) fn bytes(
        &self,
        spec: &InputSpec,
        patch: usize,
        record: &[(&str, String)],
    ) -> Result<Vec<u8>> {
        match self {
            Model::Patches(n) => {
                crate::learn::onnx::model_bytes(&n.arch(), &weights_of(n)?, spec, patch, record)
            }
            Model::Points(n) => {
                crate::learn::onnx::points_model_bytes(&n.arch, &n.weights()?, spec, patch, record)
            }
        }
    }
}

/// The candle forward pass of `net` on an `[N, C, P, P]` input, as plain numbers (parity
/// checks against tract and onnxruntime).
pub fn forward_values(net: &Net, input: Vec<f32>, shape: [usize; 4]) -> Result<Vec<f32>> {
    let x = Tensor::from_vec(input, shape.to_vec(), &Device::Cpu).map_err(ce)?;
    net.forward(&x)
        .and_then(|y| y.flatten_all())
        .and_then(|y| y.to_vec1::<f32>())
        .map_err(ce)
}

/// Where a run starts: seeded weights, or a model's (fine-tuning), which also fixes the size,
/// P and the inputs.
pub(super) struct Start {
    pub net: Model,
    pub patch: usize,
    pub spec: InputSpec,
    /// The fine-tuned model's path.
    pub init_name: Option<String>,
}

impl Model {
    /// The network `cfg` starts from.
    pub(super) fn start(cfg: &TrainConfig) -> Result<Start> {
        Ok(match &cfg.init {
            None => {
                let spec = InputSpec {
                    channels: cfg.channels.clone(),
                    ..InputSpec::default()
                };
                let net = if cfg.points {
                    let arch = crate::learn::arch::EncHead {
                        features: cfg.arch.base,
                        relative: cfg.relative,
                    };
                    Model::Points(crate::learn::points::PointsNet::seeded(arch, cfg.seed)?)
                } else {
                    let arch = Arch {
                        base: cfg.arch.base,
                        in_channels: spec.channels.len(),
                    };
                    Model::Patches(init_net(arch, cfg.seed)?)
                };
                Start {
                    net,
                    patch: cfg.patch,
                    spec,
                    init_name: None,
                }
            }
            Some(init) => {
                let (path, bytes) = init_bytes(init)?;
                let (arch, patch, spec, weights) = crate::learn::onnx::read_weights(&path, &bytes)?;
                Start {
                    net: Model::from_weights(arch, &weights)?,
                    patch,
                    spec,
                    init_name: Some(path.display().to_string()),
                }
            }
        })
    }
}
