//! IP-Basic's image planes and their pixels: plain depths for a run, or depths that carry the
//! point and stage that gave them (the inspector's path), and the per-pixel-type row kernels.




/// The reference's "no depth" threshold (m), before and after the inversion.
pub(crate) const EMPTY: f32 = 0.1;
/// No point carried (an empty pixel).
pub(crate) const NONE: u32 = u32::MAX;

/// A pixel of a working map: its value in the fill's domain (inverted depth, or disparity)
/// and, on the inspector's path, the point the value came from. A run fills plain `f32`s (the
/// min / max of the median network vectorise); the inspector replays the same stages on
/// [`Tracked`] pixels, so both give the same values.
pub(crate) trait Px: Copy + Send + Sync + 'static {
    /// Carries points and stages (the inspector's path).
    const TRACK: bool;
    fn v(self) -> f32;
    fn label(self) -> u32;
    fn make(v: f32, label: u32) -> Self;
    /// (lower, higher) by value; on a tie the order stays.
    fn sort2(a: Self, b: Self) -> (Self, Self);
    /// One row of the 5×5 median: `rows` holds the five padded rows around it (`wp` wide).
    fn median_row(rows: &[Self], wp: usize, out: &mut [Self]) {
        median_row_plain(rows, wp, out);
    }
}

impl Px for f32 {
    const TRACK: bool = false;
    #[inline(always)]
    fn v(self) -> f32 {
        self
    }
    #[inline(always)]
    fn label(self) -> u32 {
        NONE
    }
    #[inline(always)]
    fn make(v: f32, _: u32) -> f32 {
        v
    }
    #[inline(always)]
    fn sort2(a: f32, b: f32) -> (f32, f32) {
        // Written as compares (not f32::min / max, whose NaN rule costs extra instructions)
        // so they compile to the CPU's min / max; the maps hold no NaN.
        if b < a {
            (b, a)
        } else {
            (a, b)
        }
    }
    fn median_row(rows: &[f32], wp: usize, out: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked on the line above).
            unsafe { median_row_avx2(rows, wp, out) };
            return;
        }
        median_row_plain(rows, wp, out);
    }
}

/// A value and the index of the point it came from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Tracked {
    pub(crate) v: f32,
    pub(crate) l: u32,
}

impl Px for Tracked {
    const TRACK: bool = true;
    fn v(self) -> f32 {
        self.v
    }
    fn label(self) -> u32 {
        self.l
    }
    fn make(v: f32, l: u32) -> Tracked {
        Tracked { v, l }
    }
    fn sort2(a: Tracked, b: Tracked) -> (Tracked, Tracked) {
        if b.v < a.v {
            (b, a)
        } else {
            (a, b)
        }
    }
}

/// A working map.
#[derive(Clone)]
pub(crate) struct Plane<P: Px> {
    pub(crate) w: usize,
    pub(crate) h: usize,
    pub(crate) d: Vec<P>,
}

impl<P: Px> Plane<P> {
    pub(crate) fn empty(w: usize, h: usize) -> Plane<P> {
        Plane {
            w,
            h,
            d: vec![P::make(0.0, NONE); w * h],
        }
    }
}

/// Declares the median network once: the comparator list (`MEDIAN25`, which the tests check)
/// and the same comparators unrolled over L pixels at once (`median25_lanes`), so that the 25
/// wires live in registers rather than in memory.
macro_rules! median_network {
    ($(($a:literal, $b:literal)),* $(,)?) => {
        /// A selection network for the median of 25 (the published 99-comparator one of
        /// N. Devillard's `opt_med25`; its correctness on every input is checked exhaustively
        /// by the 0-1 principle in the tests): after it, wire 12 holds the median.
        #[cfg_attr(not(test), allow(dead_code))]
        pub(super) const MEDIAN25: [(u8, u8); 99] = [$(($a, $b)),*];

        /// Runs `MEDIAN25` on the wires `$v` (an array of 25) with the compare-exchange
        /// `$pair` of `$x`, `$y` giving (lower, higher), unrolled, so that the wires can live
        /// in registers.
        macro_rules! median25 {
            ($v:ident, |$x:ident, $y:ident| $pair:expr) => {
                $({
                    let $x = $v[$a];
                    let $y = $v[$b];
                    let (lo, hi) = $pair;
                    $v[$a] = lo;
                    $v[$b] = hi;
                })*
            };
        }
    };
}

median_network!(
    (0, 1), (3, 4), (2, 4), (2, 3), (6, 7), (5, 7), (5, 6), (9, 10), (8, 10), (8, 9), (12, 13),
    (11, 13), (11, 12), (15, 16), (14, 16), (14, 15), (18, 19), (17, 19), (17, 18), (21, 22),
    (20, 22), (20, 21), (23, 24), (2, 5), (3, 6), (0, 6), (0, 3), (4, 7), (1, 7), (1, 4),
    (11, 14), (8, 14), (8, 11), (12, 15), (9, 15), (9, 12), (13, 16), (10, 16), (10, 13),
    (20, 23), (17, 23), (17, 20), (21, 24), (18, 24), (18, 21), (19, 22), (8, 17), (9, 18),
    (0, 18), (0, 9), (10, 19), (1, 19), (1, 10), (11, 20), (2, 20), (2, 11), (12, 21), (3, 21),
    (3, 12), (13, 22), (4, 22), (4, 13), (14, 23), (5, 23), (5, 14), (15, 24), (6, 24), (6, 15),
    (7, 16), (7, 19), (13, 21), (15, 23), (7, 13), (7, 15), (1, 9), (3, 11), (5, 17), (11, 17),
    (9, 17), (4, 10), (6, 12), (7, 14), (4, 6), (4, 7), (12, 14), (10, 14), (6, 7), (10, 12),
    (6, 10), (6, 17), (12, 17), (7, 17), (7, 10), (12, 18), (7, 12), (10, 18), (12, 20),
    (10, 20), (10, 12),
);

/// One row of the median, pixel by pixel: wire k of pixel x is its padded neighbour
/// (x + k mod 5, k / 5).
fn median_row_plain<P: Px>(rows: &[P], wp: usize, out: &mut [P]) {
    for (x, o) in out.iter_mut().enumerate() {
        let mut v: [P; 25] = std::array::from_fn(|k| rows[(k / 5) * wp + x + k % 5]);
        median25!(v, |a, b| P::sort2(a, b));
        *o = v[12];
    }
}

/// One row of the f32 median with AVX2, eight pixels per register (`rows` has at least
/// 7 + 4 columns past the row's last pixel). The same comparisons as [`Px::sort2`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn median_row_avx2(rows: &[f32], wp: usize, out: &mut [f32]) {
    use std::arch::x86_64::{__m256, _mm256_loadu_ps, _mm256_max_ps, _mm256_min_ps, _mm256_storeu_ps};
    let w = out.len();
    for x0 in (0..w).step_by(8) {
        macro_rules! ld {
            ($k:expr) => {{
                let s = ($k / 5) * wp + x0 + $k % 5;
                let c: &[f32] = &rows[s..s + 8];
                // SAFETY: `c` holds 8 floats (an unaligned load).
                unsafe { _mm256_loadu_ps(c.as_ptr()) }
            }};
        }
        let mut v: [__m256; 25] = [
            ld!(0), ld!(1), ld!(2), ld!(3), ld!(4), ld!(5), ld!(6), ld!(7), ld!(8), ld!(9),
            ld!(10), ld!(11), ld!(12), ld!(13), ld!(14), ld!(15), ld!(16), ld!(17), ld!(18),
            ld!(19), ld!(20), ld!(21), ld!(22), ld!(23), ld!(24),
        ];
        // min_ps(b, a) = b < a ? b : a and max_ps(a, b) = a > b ? a : b: sort2's pair.
        median25!(v, |a, b| (_mm256_min_ps(b, a), _mm256_max_ps(a, b)));
        let mut m = [0f32; 8];
        // SAFETY: `m` holds 8 floats (an unaligned store).
        unsafe { _mm256_storeu_ps(m.as_mut_ptr(), v[12]) };
        let n = 8.min(w - x0);
        out[x0..x0 + n].copy_from_slice(&m[..n]);
    }
}
