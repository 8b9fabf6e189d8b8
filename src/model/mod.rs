//! The S³ model contract, shared by inference (the `s3` expansion) and training (the `learn`
//! module), which both import it: the patch inputs a network reads, their channels, and the check of an
//! ONNX file against the contract.
//!
//! One function, [`extract_patches`], builds the network input for both training and
//! inference, so the two can never disagree on what a patch is.
//!
//! The contract (also in the README):
//! - input `patches`: f32 `[N, C, P, P]`, the crop centred on a sparse point, the point at
//!   row/column `P / 2`; output `confidence`: f32 `[N, 1, P, P]` in [0, 1]; N is dynamic.
//! - `metadata_props` (keys under [`meta`]) give the contract version, P, the channels in
//!   order and the RGB normalisation; the training record (data, recipe, command, seed,
//!   steps) is carried along and shown to the user.

pub mod onnx;

use image::RgbImage;

use crate::signal::{SparsePoint, SparseSignal};
use crate::{Error, Result};

/// `metadata_props` keys.
pub mod meta {
    /// Must equal [`super::CONTRACT`].
    pub const CONTRACT: &str = "superdense.contract";
    /// The patch side P the model was trained on (the default `--s3-patch`).
    pub const PATCH: &str = "superdense.patch";
    /// Any P that is a multiple of this works (a fully convolutional model); 0 = only `PATCH`.
    pub const PATCH_MULTIPLE: &str = "superdense.patch_multiple";
    /// Comma-separated channel names, in input order (see [`super::Channel`]).
    pub const CHANNELS: &str = "superdense.channels";
    /// RGB normalisation: x' = (x / 255 − mean) / std, one value or three (R, G, B).
    pub const RGB_MEAN: &str = "superdense.rgb_mean";
    pub const RGB_STD: &str = "superdense.rgb_std";
    /// `sparse_logratio` = min(scale · |ln(v / v_centre)|, clip).
    pub const LOGRATIO_SCALE: &str = "superdense.logratio_scale";
    pub const LOGRATIO_CLIP: &str = "superdense.logratio_clip";
    /// The training record.
    pub const ARCH: &str = "superdense.arch";
    pub const TRAINING_DATA: &str = "superdense.training_data";
    pub const RECIPE: &str = "superdense.recipe";
    pub const COMMAND: &str = "superdense.command";
    pub const SEED: &str = "superdense.seed";
    pub const STEPS: &str = "superdense.steps";
    pub const LOSS: &str = "superdense.loss";
    /// Scores on held-out synthetic scenes at the end of training.
    pub const VALIDATION: &str = "superdense.validation";
    /// Which real frames trained the model and which validated it (`superdense train --real`).
    pub const SPLIT: &str = "superdense.split";
    /// The model a fine-tuning run started from (`superdense train --init`).
    pub const FINE_TUNED_FROM: &str = "superdense.fine_tuned_from";
    /// Contract 2: the intermediate tensor [H·W, F] that depends on `image` alone; the rest of
    /// the graph (the per-point head) is run on it in batches of points.
    pub const FEATURES: &str = "superdense.features";
    /// The fraction of the points the model is meant to expand (the default `--s3-sample-rate`),
    /// in (0, 1]; absent: [`super::PATCH_SAMPLE_RATE`] for contract 1,
    /// [`super::POINTS_SAMPLE_RATE`] for contract 2.
    pub const SAMPLE_RATE: &str = "superdense.sample_rate";
}

/// The default sample rate of a patch-contract model without [`meta::SAMPLE_RATE`]: its cost
/// is per patch, so a quarter of the points (supplementary §1's trade-off, docs/RESULTS.md).
pub const PATCH_SAMPLE_RATE: f32 = 0.25;
/// The default sample rate of a points-contract model without [`meta::SAMPLE_RATE`]: every
/// point (the paper: maximise the sample rate), which its per-point head makes affordable.
pub const POINTS_SAMPLE_RATE: f32 = 1.0;

/// The patch contract: input `patches` [N, C, P, P] → `confidence` [N, 1, P, P].
pub const CONTRACT: &str = "s3-confidence/1";

/// The points contract: inputs `image` [1, C, H, W] (the whole image, channels per
/// image pixel) and `points` [N, 3] (x, y, value of each centre) → `confidence` [N, 1, P, P],
/// the same placement as [`CONTRACT`]. The graph names (meta [`meta::FEATURES`]) a tensor that
/// depends on the image alone, so the encoder runs once per image and the head once per batch.
pub const CONTRACT_POINTS: &str = "s3-confidence/2";

/// One input channel of a patch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channel {
    /// Normalised colour (border pixels repeated outside the image).
    R,
    G,
    B,
    /// Normalised BT.601 luma, for intensity-only models like the paper's.
    Gray,
    /// At every sparse point of the patch: min(scale · |ln(v / v_centre)|, clip); 0 elsewhere.
    /// The same for depth and disparity signals (|ln| of a ratio is unit-free and symmetric).
    SparseLogratio,
    /// 1 at sparse points of the patch, 0 elsewhere.
    SparseMask,
    /// Distance to the centre over P / 2.
    Radius,
    /// How far the pixel's colour is from the centre's: the mean over R, G, B of
    /// |I(p) − I(centre)| / 255, over `rgb_std[0]` (the colour channels' scale). The cue of the
    /// ad-hoc baseline's colour threshold, given to the network rather than relearnt.
    ColorDistance,
    /// The sparse value itself at sparse points, 0 elsewhere.
    SparseValue,
    /// At every pixel, the value of its nearest sparse point (Euclidean distance in pixels;
    /// [`nearest_points`]): where the signal says the depth is, for a per-pixel head.
    NearestValue,
    /// At every pixel, the distance in pixels to its nearest sparse point (the point
    /// [`Channel::NearestValue`] reads): how much nearer than a patch's centre some other point
    /// lies, for a head that weighs a patch down where another point is closer.
    NearestDistance,
}

impl Channel {
    /// Every channel, in the order the contract lists them.
    pub const ALL: [Channel; 11] = [
        Channel::R,
        Channel::G,
        Channel::B,
        Channel::Gray,
        Channel::SparseLogratio,
        Channel::SparseMask,
        Channel::Radius,
        Channel::ColorDistance,
        Channel::SparseValue,
        Channel::NearestValue,
        Channel::NearestDistance,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Channel::R => "r",
            Channel::G => "g",
            Channel::B => "b",
            Channel::Gray => "gray",
            Channel::SparseLogratio => "sparse_logratio",
            Channel::SparseMask => "sparse_mask",
            Channel::Radius => "radius",
            Channel::ColorDistance => "color_distance",
            Channel::SparseValue => "sparse_value",
            Channel::NearestValue => "nearest_value",
            Channel::NearestDistance => "nearest_distance",
        }
    }
    pub fn parse(s: &str) -> Option<Channel> {
        Channel::ALL.into_iter().find(|c| c.name() == s.trim())
    }

    /// Whether the channel is a property of an image pixel alone (contract 2's `image` can
    /// carry it), not of a pixel relative to a patch's centre.
    pub fn per_image(self) -> bool {
        !matches!(
            self,
            Channel::SparseLogratio | Channel::Radius | Channel::ColorDistance
        )
    }

    /// The per-image channel of `rgb` at a pixel whose sparse value is `v` (`NaN` = none) and
    /// whose nearest point's value and distance are `nearest`; `None` for a channel relative
    /// to a centre.
    fn at_pixel(self, spec: &InputSpec, rgb: [f32; 3], v: f32, nearest: [f32; 2]) -> Option<f32> {
        Some(match self {
            Channel::R => (rgb[0] / 255.0 - spec.rgb_mean[0]) / spec.rgb_std[0],
            Channel::G => (rgb[1] / 255.0 - spec.rgb_mean[1]) / spec.rgb_std[1],
            Channel::B => (rgb[2] / 255.0 - spec.rgb_mean[2]) / spec.rgb_std[2],
            Channel::Gray => {
                let g = (0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2]) / 255.0;
                (g - spec.rgb_mean[0]) / spec.rgb_std[0]
            }
            Channel::SparseMask => {
                if v.is_nan() {
                    0.0
                } else {
                    1.0
                }
            }
            Channel::SparseValue => {
                if v.is_nan() {
                    0.0
                } else {
                    v
                }
            }
            Channel::NearestValue => nearest[0],
            Channel::NearestDistance => nearest[1],
            Channel::SparseLogratio | Channel::Radius | Channel::ColorDistance => return None,
        })
    }
}

/// The channels contract-2 models trained here read, in order.
pub const POINTS_CHANNELS: [Channel; 4] =
    [Channel::R, Channel::G, Channel::B, Channel::NearestValue];

/// The channels of the points model with the nearer-point term (`enchead-k…-rel`), in order.
pub const POINTS_REL_CHANNELS: [Channel; 5] = [
    Channel::R,
    Channel::G,
    Channel::B,
    Channel::NearestValue,
    Channel::NearestDistance,
];

/// Whether a channel is read only by the points models (a per-pixel head's input).
pub fn points_only(c: Channel) -> bool {
    matches!(c, Channel::NearestValue | Channel::NearestDistance)
}

/// A pixel rectangle `[x0, x0 + w) × [y0, y0 + h)` of an image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rect {
    pub x0: usize,
    pub y0: usize,
    pub w: usize,
    pub h: usize,
}

/// The value of each pixel's nearest point of `signal` over `rect` and its distance in pixels
/// (row-major; `NaN` without points): squared Euclidean distance, ties to the point listed
/// first (kiddo's k-d tree; the same tree and order for training and inference).
pub fn nearest_points(signal: &SparseSignal, rect: Rect) -> Vec<[f32; 2]> {
    use kiddo::{ImmutableKdTree, SquaredEuclidean};
    use rayon::prelude::*;
    let mut out = vec![[f32::NAN; 2]; rect.w * rect.h];
    if signal.points.is_empty() {
        return out;
    }
    let coords: Vec<[f32; 2]> = signal
        .points
        .iter()
        .map(|p| [p.x as f32, p.y as f32])
        .collect();
    let tree: ImmutableKdTree<f32, 2> = ImmutableKdTree::new_from_slice(&coords);
    out.par_chunks_mut(rect.w).enumerate().for_each(|(y, row)| {
        for (x, o) in row.iter_mut().enumerate() {
            let q = [(rect.x0 + x) as f32, (rect.y0 + y) as f32];
            let n = tree.nearest_one::<SquaredEuclidean>(&q);
            *o = [signal.points[n.item as usize].value, n.distance.sqrt()];
        }
    });
    out
}

/// Contract 2's `image` input over `rect` (the whole image at inference; a crop in training):
/// `[C, rect.h, rect.w]` values, channel-major. Channels relative to a centre are 0 (the
/// contract check refuses them).
pub fn image_input(
    spec: &InputSpec,
    image: &RgbImage,
    signal: &SparseSignal,
    sparse: &SparseLookup,
    rect: Rect,
) -> Vec<f32> {
    let (w, hw) = (image.width() as usize, rect.w * rect.h);
    let raw = image.as_raw();
    let nearest = if spec.channels.iter().any(|c| points_only(*c)) {
        nearest_points(signal, rect)
    } else {
        Vec::new()
    };
    let mut out = vec![0f32; spec.channels.len() * hw];
    for y in 0..rect.h {
        for x in 0..rect.w {
            let q = (rect.y0 + y) * w + rect.x0 + x;
            let rgb = [
                raw[3 * q] as f32,
                raw[3 * q + 1] as f32,
                raw[3 * q + 2] as f32,
            ];
            let v = sparse.values[(rect.y0 + y) * sparse.width + rect.x0 + x];
            let n = nearest
                .get(y * rect.w + x)
                .copied()
                .unwrap_or([f32::NAN; 2]);
            for (ch, kind) in spec.channels.iter().enumerate() {
                out[ch * hw + y * rect.w + x] = kind.at_pixel(spec, rgb, v, n).unwrap_or(0.0);
            }
        }
    }
    out
}

/// How patches are built for a model: everything the metadata says about its input.
#[derive(Clone, Debug, PartialEq)]
pub struct InputSpec {
    pub channels: Vec<Channel>,
    pub rgb_mean: [f32; 3],
    pub rgb_std: [f32; 3],
    pub logratio_scale: f32,
    pub logratio_clip: f32,
}

impl Default for InputSpec {
    /// The input of the models this project trains.
    fn default() -> Self {
        InputSpec {
            channels: vec![
                Channel::R,
                Channel::G,
                Channel::B,
                Channel::SparseLogratio,
                Channel::SparseMask,
                Channel::Radius,
            ],
            rgb_mean: [0.5; 3],
            rgb_std: [0.25; 3],
            logratio_scale: 10.0,
            logratio_clip: 3.0,
        }
    }
}

impl InputSpec {
    pub fn channel_list(&self) -> String {
        self.channels
            .iter()
            .map(|c| c.name())
            .collect::<Vec<_>>()
            .join(",")
    }
}

/// The sparse values of a signal as a dense lookup (`NaN` = no point).
pub struct SparseLookup {
    width: usize,
    height: usize,
    values: Vec<f32>,
}

impl SparseLookup {
    pub fn new(signal: &SparseSignal) -> Self {
        SparseLookup {
            width: signal.width,
            height: signal.height,
            values: signal.to_map().data,
        }
    }
}

/// The image pixel under pixel (i, j) of the P×P patch centred on `p`, as a row-major index
/// into a `w`×`h` image (the contract's placement: (x − P/2 + j, y − P/2 + i)); `None` outside.
#[inline]
pub fn patch_pixel(
    p: &SparsePoint,
    i: usize,
    j: usize,
    patch: usize,
    w: usize,
    h: usize,
) -> Option<usize> {
    let half = patch / 2;
    let x = (p.x as usize + j).checked_sub(half)?;
    let y = (p.y as usize + i).checked_sub(half)?;
    (x < w && y < h).then_some(y * w + x)
}

/// Writes the `[N, C, P, P]` input for the patches centred on `centres` into `out`
/// (`out.len()` = N·C·P·P). Pixel (i, j) of a patch is image pixel
/// (cx − P/2 + j, cy − P/2 + i); outside the image the colour of the nearest border pixel is
/// used and there are no sparse points.
pub fn extract_patches(
    spec: &InputSpec,
    patch: usize,
    image: &RgbImage,
    sparse: &SparseLookup,
    centres: &[SparsePoint],
    out: &mut [f32],
) {
    let (w, h) = (image.width() as i64, image.height() as i64);
    let c = spec.channels.len();
    let pp = patch * patch;
    let half = (patch / 2) as i64;
    let raw = image.as_raw();
    debug_assert_eq!(out.len(), centres.len() * c * pp);
    debug_assert_eq!((sparse.width as i64, sparse.height as i64), (w, h));
    let inv_half = 1.0 / (patch as f32 / 2.0);
    for (k, p) in centres.iter().enumerate() {
        let base = &mut out[k * c * pp..(k + 1) * c * pp];
        let vc = p.value.abs().max(1e-6);
        let cpx = ((p.y as i64).clamp(0, h - 1) as usize * w as usize
            + (p.x as i64).clamp(0, w - 1) as usize)
            * 3;
        let centre = [raw[cpx] as f32, raw[cpx + 1] as f32, raw[cpx + 2] as f32];
        for i in 0..patch {
            let y = p.y as i64 - half + i as i64;
            let yc = y.clamp(0, h - 1) as usize;
            for j in 0..patch {
                let x = p.x as i64 - half + j as i64;
                let xc = x.clamp(0, w - 1) as usize;
                let px = (yc * w as usize + xc) * 3;
                let rgb = [raw[px] as f32, raw[px + 1] as f32, raw[px + 2] as f32];
                let inside = x >= 0 && y >= 0 && x < w && y < h;
                let v = if inside {
                    sparse.values[y as usize * sparse.width + x as usize]
                } else {
                    f32::NAN
                };
                let o = i * patch + j;
                for (ch, kind) in spec.channels.iter().enumerate() {
                    if let Some(value) = kind.at_pixel(spec, rgb, v, [f32::NAN; 2]) {
                        base[ch * pp + o] = value;
                        continue;
                    }
                    base[ch * pp + o] = match kind {
                        Channel::SparseLogratio => {
                            if v.is_nan() {
                                0.0
                            } else {
                                (spec.logratio_scale * (v.abs().max(1e-6) / vc).ln().abs())
                                    .min(spec.logratio_clip)
                            }
                        }
                        Channel::Radius => {
                            let dx = j as f32 - half as f32;
                            let dy = i as f32 - half as f32;
                            (dx * dx + dy * dy).sqrt() * inv_half
                        }
                        Channel::ColorDistance => {
                            let d = (rgb[0] - centre[0]).abs()
                                + (rgb[1] - centre[1]).abs()
                                + (rgb[2] - centre[2]).abs();
                            d / (3.0 * 255.0) / spec.rgb_std[0]
                        }
                        // Per-image channels were written above.
                        _ => 0.0,
                    };
                }
            }
        }
    }
}

/// The S³ sample rate (supplementary §1): which points are expanded, the rest stay raw.
/// A fixed-seed shuffle, so the same signal and rate always pick the same points.
pub fn sample_points(n: usize, rate: f32, seed: u64) -> Vec<usize> {
    use rand::seq::SliceRandom;
    use rand::SeedableRng;
    let k = ((n as f64) * rate.clamp(0.0, 1.0) as f64).round() as usize;
    let mut idx: Vec<usize> = (0..n).collect();
    if k >= n {
        return idx;
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    idx.shuffle(&mut rng);
    idx.truncate(k);
    idx.sort_unstable();
    idx
}

/// Checks an `--s3-patch` value against a model's metadata.
pub fn check_patch(patch: usize, trained: usize, multiple: usize) -> Result<()> {
    let ok = if multiple == 0 {
        patch == trained
    } else {
        patch >= multiple && patch.is_multiple_of(multiple) && patch <= 128
    };
    if ok {
        Ok(())
    } else if multiple == 0 {
        Err(Error::param(
            "s3_patch",
            format!("this model only takes P = {trained}, got {patch}"),
        ))
    } else {
        Err(Error::param(
            "s3_patch",
            format!("must be a multiple of {multiple} up to 128 for this model, got {patch}"),
        ))
    }
}

/// Checks what a model returned against the contract: every confidence finite and in
/// [0, 1]. `values` holds P² values a point (row-major), the points of one call in order;
/// `model` names the file, `output` the tensor. The error gives the first bad value and
/// where it is. A confidence outside [0, 1] breaks Eq. 1 and 2: +inf makes C = 1 where
/// G_exp is inf / inf = NaN, a negative one subtracts a point from its neighbours.
pub fn check_confidences(
    model: &std::path::Path,
    output: &str,
    values: &[f32],
    patch: usize,
) -> Result<()> {
    let Some(i) = values.iter().position(|c| !(0.0..=1.0).contains(c)) else {
        return Ok(());
    };
    let pp = (patch * patch).max(1);
    let (k, q) = (i / pp, i % pp);
    let patch = patch.max(1);
    Err(Error::format(
        model,
        format!(
            "output '{output}' gave {} for point {k} of a call at patch pixel ({}, {}): the \
             contract needs every confidence finite and in [0, 1]",
            values[i],
            q % patch,
            q / patch
        ),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Random outputs with bad values (NaN, ±inf, below 0, above 1) put anywhere: refused
    /// exactly when one is there, the first one named with its place.
    #[test]
    fn a_confidence_outside_0_1_is_refused_with_the_first_bad_value() {
        use proptest::prelude::*;
        let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
            cases: 256,
            failure_persistence: None,
            ..ProptestConfig::default()
        });
        let bad = prop_oneof![
            Just(f32::NAN),
            Just(f32::INFINITY),
            Just(f32::NEG_INFINITY),
            -1e30f32..-1e-7,
            1.000_001f32..1e30,
        ];
        let case = (
            1usize..5,
            proptest::collection::vec(0f32..=1.0, 1..80),
            proptest::collection::vec((any::<proptest::sample::Index>(), bad), 0..3),
        );
        runner
            .run(&case, |(patch, mut values, bads)| {
                let n = values.len();
                for (at, v) in &bads {
                    values[at.index(n)] = *v;
                }
                let first = values.iter().position(|c| !(0.0..=1.0).contains(c));
                let r =
                    check_confidences(std::path::Path::new("m.onnx"), "confidence", &values, patch);
                match (first, r) {
                    (None, Ok(())) => {}
                    (Some(i), Err(e)) => {
                        let e = e.to_string();
                        let pp = patch * patch;
                        prop_assert!(e.contains("m.onnx") && e.contains("'confidence'"), "{e}");
                        prop_assert!(
                            e.contains(&format!("gave {} for point {} ", values[i], i / pp)),
                            "{e}"
                        );
                    }
                    (f, r) => prop_assert!(false, "first bad {:?}, result {:?}", f, r),
                }
                Ok(())
            })
            .unwrap();
    }

    #[test]
    fn patches_are_centred_padded_and_carry_the_sparse_channels() {
        let mut img = RgbImage::new(6, 5);
        for (x, y, p) in img.enumerate_pixels_mut() {
            *p = image::Rgb([(x * 40) as u8, (y * 50) as u8, 7]);
        }
        let signal = SparseSignal {
            width: 6,
            height: 5,
            points: vec![
                SparsePoint {
                    x: 0,
                    y: 0,
                    value: 10.0,
                },
                SparsePoint {
                    x: 2,
                    y: 1,
                    value: 20.0,
                },
            ],
            source: "t".into(),
        };
        let spec = InputSpec::default();
        let lookup = SparseLookup::new(&signal);
        let p = 4;
        let mut out = vec![0.0; 6 * p * p];
        extract_patches(&spec, p, &img, &lookup, &signal.points[..1], &mut out);
        let at = |ch: usize, i: usize, j: usize| out[ch * p * p + i * p + j];
        // The centre (2, 2) is the point itself: R = 0 → (0 − 0.5)/0.25.
        assert_eq!(at(0, 2, 2), -2.0);
        assert_eq!(at(4, 2, 2), 1.0);
        assert_eq!(at(3, 2, 2), 0.0);
        // Outside the image: the border colour, no sparse point.
        assert_eq!(at(0, 0, 0), at(0, 2, 2));
        assert_eq!(at(4, 0, 0), 0.0);
        // The other point (2, 1) lies outside a P = 4 patch around (0, 0).
        assert!((0..p * p).all(|o| out[4 * p * p + o] == 0.0 || o == 2 * p + 2));
        // With P = 8 it is at row 1 + 4, column 2 + 4: |ln 2| · 10 clipped to 3.
        let mut out8 = vec![0.0; 6 * 64];
        extract_patches(&spec, 8, &img, &lookup, &signal.points[..1], &mut out8);
        assert_eq!(out8[3 * 64 + 5 * 8 + 6], 3.0);
        assert_eq!(out8[4 * 64 + 5 * 8 + 6], 1.0);
        // Radius channel: 1 at P/2 from the centre.
        assert_eq!(out8[5 * 64 + 4 * 8], 1.0);
    }

    #[test]
    fn the_colour_distance_channel_is_the_mean_difference_to_the_centre() {
        let mut img = RgbImage::new(6, 5);
        for (x, y, p) in img.enumerate_pixels_mut() {
            *p = image::Rgb([(x * 40) as u8, (y * 50) as u8, 7]);
        }
        let signal = SparseSignal {
            width: 6,
            height: 5,
            points: vec![SparsePoint {
                x: 2,
                y: 1,
                value: 20.0,
            }],
            source: "t".into(),
        };
        let spec = InputSpec {
            channels: vec![Channel::ColorDistance],
            ..InputSpec::default()
        };
        assert_eq!(
            Channel::parse("color_distance"),
            Some(Channel::ColorDistance)
        );
        for c in Channel::ALL {
            assert_eq!(Channel::parse(c.name()), Some(c));
        }
        assert_eq!(Channel::parse("depth"), None);
        let p = 4;
        let mut out = vec![0.0; p * p];
        extract_patches(
            &spec,
            p,
            &img,
            &SparseLookup::new(&signal),
            &signal.points,
            &mut out,
        );
        // The centre (row 2, column 2) is the point: 0.
        assert_eq!(out[2 * p + 2], 0.0);
        // Patch pixel (3, 3) is image pixel (3, 2): |120 − 80| + |100 − 50| + 0 = 90, over
        // 3 · 255 and the colour scale 0.25.
        let expected = 90.0 / (3.0 * 255.0) / 0.25;
        assert!(
            (out[3 * p + 3] - expected).abs() < 1e-6,
            "{}",
            out[3 * p + 3]
        );
        // Outside the image (row 0 is y = −1): the border pixel's colour, as for R, G, B.
        assert_eq!(out[0], out[p]);
    }

    #[test]
    fn patch_pixels_follow_the_contract_placement() {
        let p = SparsePoint {
            x: 5,
            y: 0,
            value: 1.0,
        };
        // P = 4: the point is at row/column 2; (i, j) = (2, 2) is the point itself.
        assert_eq!(patch_pixel(&p, 2, 2, 4, 6, 5), Some(5));
        assert_eq!(patch_pixel(&p, 1, 2, 4, 6, 5), None, "above the image");
        assert_eq!(patch_pixel(&p, 2, 3, 4, 6, 5), None, "right of the image");
        assert_eq!(patch_pixel(&p, 3, 0, 4, 6, 5), Some(6 + 3));
    }

    #[test]
    fn sample_rate_is_seeded_and_sized() {
        let a = sample_points(1000, 0.25, 3);
        assert_eq!(a.len(), 250);
        assert_eq!(a, sample_points(1000, 0.25, 3));
        assert_ne!(a, sample_points(1000, 0.25, 4));
        assert_eq!(sample_points(10, 1.0, 0).len(), 10);
    }
}
