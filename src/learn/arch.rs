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
}
