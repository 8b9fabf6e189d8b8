//! One step's batch: the points drawn for expansion, their patches of network input, and
//! the windows of the scene they cover.

use candle_core::{Device, Tensor};

use crate::learn::conv::ce;
use crate::model::{extract_patches, InputSpec, SparseLookup};
use crate::signal::{SparsePoint, SparseSignal};
use crate::Result;
use image::RgbImage;

/// One step's tensors and the plain numbers behind them.
pub(crate) struct Batch {
    /// The patch model's input (None for the points model, which reads the scene itself).
    pub(crate) x: Option<Tensor>,
    /// The expanded points.
    pub(crate) centres: Vec<SparsePoint>,
    /// Per patch pixel: its image pixel (or `hw` outside the image).
    pub(crate) pix: Vec<u32>,
    /// Per patch pixel: the centre's value.
    pub(crate) vals: Vec<f32>,
    pub(crate) k: usize,
}

pub(crate) fn build_batch(
    spec: &InputSpec,
    patch: usize,
    left: &RgbImage,
    signal: &SparseSignal,
    chosen: &[SparsePoint],
    with_patches: bool,
) -> Result<Batch> {
    let (w, h) = (signal.width, signal.height);
    let c = spec.channels.len();
    let pp = patch * patch;
    let x = if with_patches {
        let mut input = vec![0f32; chosen.len() * c * pp];
        extract_patches(
            spec,
            patch,
            left,
            &SparseLookup::new(signal),
            chosen,
            &mut input,
        );
        Some(Tensor::from_vec(input, (chosen.len(), c, patch, patch), &Device::Cpu).map_err(ce)?)
    } else {
        None
    };
    let mut pix = Vec::with_capacity(chosen.len() * pp);
    let mut vals = Vec::with_capacity(chosen.len() * pp);
    for p in chosen {
        for i in 0..patch {
            for j in 0..patch {
                let q = crate::model::patch_pixel(p, i, j, patch, w, h).unwrap_or(w * h);
                pix.push(q as u32);
                vals.push(p.value);
            }
        }
    }
    Ok(Batch {
        x,
        centres: chosen.to_vec(),
        pix,
        vals,
        k: chosen.len(),
    })
}
