//! Colour maps: turbo for values (one fixed range shared by every method of a scene), viridis
//! for confidence in [0, 1], and the KITTI devkit's error colours.

/// Turbo colour of `v` in `[lo, hi]` (clamped).
pub fn turbo(v: f32, lo: f32, hi: f32) -> [u8; 3] {
    let t = if hi > lo {
        ((v - lo) / (hi - lo)).clamp(0.0, 1.0)
    } else {
        0.5
    };
    let c = colorous::TURBO.eval_continuous(t as f64);
    [c.r, c.g, c.b]
}

/// Confidence in [0, 1] as a viridis colour (0 = dark purple, 1 = yellow).
pub fn confidence(c: f32) -> [u8; 3] {
    let c = colorous::VIRIDIS.eval_continuous(c.clamp(0.0, 1.0) as f64);
    [c.r, c.g, c.b]
}

/// The KITTI devkit's ten error bins: (upper edge on the min(err / 3 px, err / GT / 5 %) scale,
/// colour), blue (good) to red (bad); 1 on that scale is the D1 outlier boundary.
pub const KITTI_BINS: [(f32, [u8; 3]); 10] = [
    (0.0625, [49, 54, 149]),
    (0.125, [69, 117, 180]),
    (0.25, [116, 173, 209]),
    (0.5, [171, 217, 233]),
    (1.0, [224, 243, 248]),
    (2.0, [254, 224, 144]),
    (4.0, [253, 174, 97]),
    (8.0, [244, 109, 67]),
    (16.0, [215, 48, 39]),
    (f32::INFINITY, [165, 0, 38]),
];

/// KITTI stereo devkit error colours: the bin of `min(err / 3 px, (err / gt) / 5 %)`.
pub fn kitti_error(err: f32, gt: f32) -> [u8; 3] {
    let e = (err / 3.0).min(err / gt.abs().max(1e-6) / 0.05);
    KITTI_BINS
        .iter()
        .find(|(hi, _)| e < *hi)
        .map(|b| b.1)
        .unwrap_or([165, 0, 38])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_clamp_and_error_bins() {
        assert_eq!(turbo(-5.0, 0.0, 1.0), turbo(0.0, 0.0, 1.0));
        assert_ne!(turbo(0.0, 0.0, 1.0), turbo(1.0, 0.0, 1.0));
        assert_eq!(kitti_error(0.0, 10.0), [49, 54, 149]);
        assert_eq!(kitti_error(100.0, 10.0), [165, 0, 38]);
        // 3.1 px on 100 px is under 5 %: not an outlier yet.
        assert_eq!(kitti_error(3.1, 100.0), [224, 243, 248]);
    }
}
