//! The network: a light two-level U-Net (paper §4.1: "a light-weight version of U-Net … with
//! the last Sigmoid layer"), fully convolutional, so any P that is a multiple of 4 works.
//!
//! ```text
//! x[C,P,P] → enc0a 3×3 (b) → enc0b 3×3 (b) ─────────────────────────────┐
//!          → maxpool 2 → enc1a 3×3 (2b) → enc1b 3×3 (2b) ──────────┐      │
//!          → maxpool 2 → mid 3×3 (4b) → up 2 → concat → dec1 3×3 (2b)
//!                                           → up 2 → concat → dec0 3×3 (b) → head 1×1 (1) → σ
//! ```
//! Every 3×3 conv has padding 1 and a ReLU. The candle model (training) and the ONNX writer
//! both build this from [`Arch::convs`], the one list of layer names and shapes.

/// A network size: `base` channels at full resolution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Arch {
    pub base: usize,
    pub in_channels: usize,
}

/// One convolution: name, output and input channels, kernel side.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvShape {
    pub name: &'static str,
    pub out_ch: usize,
    pub in_ch: usize,
    pub kernel: usize,
}

impl Arch {
    /// The metadata name, e.g. `unet2-b8`.
    pub fn name(&self) -> String {
        format!("unet2-b{}", self.base)
    }

    pub fn parse(s: &str, in_channels: usize) -> Option<Arch> {
        let base = s.strip_prefix("unet2-b")?.parse().ok()?;
        Some(Arch { base, in_channels })
    }

    pub fn convs(&self) -> [ConvShape; 8] {
        let b = self.base;
        let c = |name, out_ch, in_ch, kernel| ConvShape {
            name,
            out_ch,
            in_ch,
            kernel,
        };
        [
            c("enc0a", b, self.in_channels, 3),
            c("enc0b", b, b, 3),
            c("enc1a", 2 * b, b, 3),
            c("enc1b", 2 * b, 2 * b, 3),
            c("mid", 4 * b, 2 * b, 3),
            c("dec1", 2 * b, 4 * b + 2 * b, 3),
            c("dec0", b, 2 * b + b, 3),
            c("head", 1, b, 1),
        ]
    }

    pub fn parameters(&self) -> usize {
        self.convs()
            .iter()
            .map(|c| c.out_ch * c.in_ch * c.kernel * c.kernel + c.out_ch)
            .sum()
    }

    /// Multiply-adds per patch of side `p`.
    pub fn macs(&self, p: usize) -> usize {
        let px = |level: usize| (p >> level) * (p >> level);
        let levels = [0, 0, 1, 1, 2, 1, 0, 0];
        self.convs()
            .iter()
            .zip(levels)
            .map(|(c, l)| c.out_ch * c.in_ch * c.kernel * c.kernel * px(l))
            .sum()
    }
}

/// A points model (contract 2, [`crate::model::CONTRACT_POINTS`]): an encoder run once over
/// the whole image and a light head run per point, so that every point can be expanded.
///
/// ```text
/// image[r,g,b] → enc0 3×3 (k) → enc1 3×3 (k) → enc2 3×3 (k, linear) = F   (once per image)
/// T(q) = [F(q), α·ln|n(q)|]   n: the value of q's nearest sparse point (channel nearest_value)
/// per point c, patch pixel p, and m, the pixel halfway from c to p:
///   C_k(p) = σ(b + w_r·radius(p) − ‖T(p) − T(c)‖₁ − β·‖T(m) − T(c)‖₁),   α, β ≥ 0
/// with the nearer-point term (`-rel`, channel nearest_distance: δ(p), the distance from p to
/// its nearest sparse point, which is 0 ≤ δ(p) ≤ |p − c| since c is one):
///   … + w_n·(|p − c| − δ(p)) / (P/2)
/// ```
/// Every conv has padding 1, `enc0`/`enc1` a ReLU. The head is a learned bilateral weight:
/// colour features learnt by the encoder, the depth of the nearest point as the range term,
/// and an edge term (the pixel halfway to p lies on any edge between c and p, so a pixel
/// beyond an edge that looks like the centre is still told apart). No convolution over the
/// patch and no hidden layer: a patch costs two gathers of k + 1 values and ≈ 4·P²·(k + 1)
/// additions, so that every point can be expanded. Confidence at other sparse points does not
/// matter (Eq. 1's output keeps every point's own value there), so the head reads no sparse
/// mask. (A hidden layer of 8 over these distances made tract's head ~2.5× slower, measured:
/// its thin matrix products run far below the machine's peak.)
///
/// The nearer-point term weighs a patch down at pixels where another point lies nearer than
/// its centre, by how much nearer. It is 0 at pixels whose nearest point is the centre, so the
/// confidence of Eq. 2 (the max over patches) keeps the nearest patch's, while Eq. 1's
/// interpolation leans towards the nearest points: where points are dense, a patch no longer
/// averages its value over the 16×16 pixels around it (on the validation frames at 15 % that
/// blur put S³'s G_exp behind the nearest-point fill; `docs/TRAINING.md`, recipe 7).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EncHead {
    /// Feature channels of the encoder.
    pub features: usize,
    /// Whether the head has the nearer-point term (and reads channel `nearest_distance`).
    pub relative: bool,
}

/// The encoder's receptive radius in pixels (three 3×3 convolutions).
pub const ENCODER_RADIUS: usize = 3;

impl EncHead {
    /// The metadata name, e.g. `enchead-k6`, or `enchead-k4-rel` with the nearer-point term.
    pub fn name(&self) -> String {
        let rel = if self.relative { "-rel" } else { "" };
        format!("enchead-k{}{rel}", self.features)
    }

    pub fn parse(s: &str) -> Option<EncHead> {
        let rest = s.strip_prefix("enchead-k")?;
        let (k, relative) = match rest.strip_suffix("-rel") {
            Some(k) => (k, true),
            None => (rest, false),
        };
        let features = k.parse().ok()?;
        (features > 0).then_some(EncHead { features, relative })
    }

    /// The channels of its `image` input, in order.
    pub fn channels(&self) -> &'static [crate::model::Channel] {
        if self.relative {
            &crate::model::POINTS_REL_CHANNELS
        } else {
            &crate::model::POINTS_CHANNELS
        }
    }

    /// The head's scalars: α, β, w_r, b, and w_n with the nearer-point term.
    pub fn head_scalars(&self) -> usize {
        if self.relative {
            5
        } else {
            4
        }
    }

    /// The encoder's convolutions (OIHW weights `<name>.weight`, `<name>.bias`).
    pub fn convs(&self) -> [ConvShape; 3] {
        let k = self.features;
        let c = |name, out_ch, in_ch| ConvShape {
            name,
            out_ch,
            in_ch,
            kernel: 3,
        };
        [c("enc0", k, 3), c("enc1", k, k), c("enc2", k, k)]
    }

    /// Every parameter tensor: name and shape. The head is `head.scalars` = [α, β, w_r, b]
    /// (and w_n).
    pub fn tensors(&self) -> Vec<(String, Vec<usize>)> {
        let mut t = Vec::new();
        for c in self.convs() {
            t.push((
                format!("{}.weight", c.name),
                vec![c.out_ch, c.in_ch, c.kernel, c.kernel],
            ));
            t.push((format!("{}.bias", c.name), vec![c.out_ch]));
        }
        t.push(("head.scalars".into(), vec![self.head_scalars()]));
        t
    }

    pub fn parameters(&self) -> usize {
        self.tensors()
            .iter()
            .map(|(_, d)| d.iter().product::<usize>())
            .sum()
    }

    /// Additions of the head per patch of side `p` (the encoder's work is per image pixel).
    pub fn macs(&self, p: usize) -> usize {
        p * p * 4 * (self.features + 1)
    }

    /// Multiply-adds of the encoder per image pixel.
    pub fn encoder_macs_per_pixel(&self) -> usize {
        self.convs().iter().map(|c| c.out_ch * c.in_ch * 9).sum()
    }
}

/// The offsets (dx, dy) of patch pixel (i, j) from its centre, and of the pixel halfway there
/// (rounded toward the centre), for every patch pixel in row-major order: the one table both
/// the ONNX graph (as constants) and the training code read.
pub fn patch_offsets(patch: usize) -> Vec<[i64; 4]> {
    let half = (patch / 2) as i64;
    (0..patch * patch)
        .map(|o| {
            let (dy, dx) = ((o / patch) as i64 - half, (o % patch) as i64 - half);
            [dx, dy, dx / 2, dy / 2]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_sizes_add_up() {
        let a = Arch {
            base: 8,
            in_channels: 6,
        };
        assert_eq!(Arch::parse(&a.name(), 6), Some(a));
        assert_eq!(Arch::parse("resnet", 6), None);
        // enc0a: 8·6·9 + 8 = 440; head: 8 + 1 = 9.
        assert!(a.parameters() > 440 + 9);
        assert_eq!(a.convs()[0].out_ch * a.convs()[0].in_ch * 9 + 8, 440);
        let b16 = Arch {
            base: 16,
            in_channels: 6,
        };
        assert!(b16.macs(16) > 3 * a.macs(16));
    }

    #[test]
    fn points_model_names_round_trip_and_offsets_halve_toward_the_centre() {
        let e = EncHead {
            features: 8,
            relative: false,
        };
        assert_eq!(EncHead::parse(&e.name()), Some(e));
        let r = EncHead {
            features: 4,
            relative: true,
        };
        assert_eq!(r.name(), "enchead-k4-rel");
        assert_eq!(EncHead::parse(&r.name()), Some(r));
        assert_eq!(EncHead::parse("enchead-k4-re"), None);
        assert_eq!(r.parameters(), 112 + 2 * 148 + 5);
        assert_eq!(r.channels().len(), 5);
        assert_eq!(EncHead::parse("enchead-k0"), None);
        assert_eq!(EncHead::parse("unet2-b4"), None);
        // enc0 8·3·9 + 8, enc1 and enc2 8·8·9 + 8, head 4.
        assert_eq!(e.parameters(), 224 + 2 * 584 + 4);
        let off = patch_offsets(4);
        assert_eq!(off.len(), 16);
        assert_eq!(off[0], [-2, -2, -1, -1]);
        assert_eq!(off[2 * 4 + 2], [0, 0, 0, 0], "the centre is row/column P/2");
        assert_eq!(off[4 + 3], [1, -1, 0, 0], "row 1, column 3");
    }
}
