//! The hot loops, compiled twice: for the baseline target and with AVX2 (+ POPCNT), chosen at
//! run time. The code is the same plain Rust; only the instructions the compiler may use differ.

/// True when this CPU can run the AVX2 variants.
pub fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("popcnt")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// A cost element: raw costs are `u8`, guided costs `u16`.
pub trait Cost: Copy + Send + Sync + Into<u16> + 'static {}
impl Cost for u8 {}
impl Cost for u16 {}

/// One SGM step along a path for one pixel:
/// `L(d) = C(d) + min(L'(d), L'(d±1) + P1, min L' + P2) − min L'`, where `prev` and `cur` are
/// padded by one sentinel on each side. Adds `L` into `sum` and returns `min L`.
#[inline(always)]
fn step_impl<T: Cost>(cost: &[T], prev: &[u16], cur: &mut [u16], sum: &mut [u16], p1: u16, p2: u16, prev_min: u16) -> u16 {
    let n = cost.len();
    let (prev, cur, sum) = (&prev[..n + 2], &mut cur[..n + 2], &mut sum[..n]);
    let jump = prev_min.saturating_add(p2);
    let mut m = u16::MAX;
    for i in 0..n {
        let near = prev[i].min(prev[i + 2]).saturating_add(p1);
        let best = prev[i + 1].min(near).min(jump);
        let v = cost[i].into().wrapping_add(best.wrapping_sub(prev_min));
        cur[i + 1] = v;
        sum[i] = sum[i].wrapping_add(v);
        m = m.min(v);
    }
    m
}

/// The start of a path: `L(d) = C(d)`.
#[inline(always)]
fn start_impl<T: Cost>(cost: &[T], cur: &mut [u16], sum: &mut [u16]) -> u16 {
    let n = cost.len();
    let mut m = u16::MAX;
    for i in 0..n {
        let v: u16 = cost[i].into();
        cur[i + 1] = v;
        sum[i] = sum[i].wrapping_add(v);
        m = m.min(v);
    }
    m
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn step_avx2<T: Cost>(cost: &[T], prev: &[u16], cur: &mut [u16], sum: &mut [u16], p1: u16, p2: u16, prev_min: u16) -> u16 {
    step_impl(cost, prev, cur, sum, p1, p2, prev_min)
}

/// [`step_impl`] with the best instructions this CPU has.
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn step<T: Cost>(avx2: bool, cost: &[T], prev: &[u16], cur: &mut [u16], sum: &mut [u16], p1: u16, p2: u16, prev_min: u16) -> u16 {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: `avx2` is only true when `has_avx2()` confirmed the CPU supports it.
        return unsafe { step_avx2(cost, prev, cur, sum, p1, p2, prev_min) };
    }
    let _ = avx2;
    step_impl(cost, prev, cur, sum, p1, p2, prev_min)
}

/// Starts a path at a pixel (no predecessor).
#[inline]
pub fn start<T: Cost>(cost: &[T], cur: &mut [u16], sum: &mut [u16]) -> u16 {
    start_impl(cost, cur, sum)
}

/// Hamming distances of one left descriptor against `right[x - d]`, d = 0..n, into `out` via a
/// lookup table of the final cost (`lut[hamming]`), out-of-image disparities set to `invalid`.
#[inline(always)]
fn census_row_impl(left: u64, right_row: &[u64], x: usize, lut: &[u8; 65], out: &mut [u8], invalid: u8) {
    for (d, o) in out.iter_mut().enumerate() {
        *o = if d <= x { lut[(left ^ right_row[x - d]).count_ones() as usize] } else { invalid };
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,popcnt")]
unsafe fn census_row_avx2(left: u64, right_row: &[u64], x: usize, lut: &[u8; 65], out: &mut [u8], invalid: u8) {
    census_row_impl(left, right_row, x, lut, out, invalid)
}

/// The census cost curve of one pixel.
#[inline]
pub fn census_costs(avx2: bool, left: u64, right_row: &[u64], x: usize, lut: &[u8; 65], out: &mut [u8], invalid: u8) {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: `avx2` is only true when `has_avx2()` confirmed AVX2 and POPCNT.
        return unsafe { census_row_avx2(left, right_row, x, lut, out, invalid) };
    }
    let _ = avx2;
    census_row_impl(left, right_row, x, lut, out, invalid)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_matches_the_recurrence_on_both_paths() {
        let cost: Vec<u8> = vec![5, 1, 9, 3];
        // prev L' = [4, 0, 7, 2], padded with sentinels.
        let s = u16::MAX / 2;
        let prev = vec![s, 4, 0, 7, 2, s];
        for avx2 in [false, has_avx2()] {
            let mut cur = vec![s; 6];
            let mut sum = vec![100u16; 4];
            let m = step(avx2, &cost, &prev, &mut cur, &mut sum, 2, 6, 0);
            // d=0: min(4, 0+2, 0+6) = 2 → 7; d=1: min(0, ..) = 0 → 1;
            // d=2: min(7, 0+2 (d=1), 6) = 2 → 11; d=3: min(2, 7+2, 6) = 2 → 5.
            assert_eq!(&cur[1..5], &[7, 1, 11, 5]);
            assert_eq!(sum, vec![107, 101, 111, 105]);
            assert_eq!(m, 1);
        }
    }
}
