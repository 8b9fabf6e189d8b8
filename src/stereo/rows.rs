//! A cost volume read one image row at a time: the matcher's stages are written against
//! [`CostRows`], so the same code runs on a volume held in memory and on one computed row by
//! row from the census descriptors (the streamed matcher, `stereo::stream`).

use super::kernels::Cost;
use super::Volume;

/// A `height × width × ndisp` cost volume whose rows can be produced on demand.
pub trait CostRows: Sync {
    type T: Cost;
    /// (width, height, ndisp).
    fn dims(&self) -> (usize, usize, usize);
    /// The constant every cost carries ([`Volume::offset`]).
    fn offset(&self) -> u32;
    /// Writes row `y` (`width × ndisp` costs, disparity innermost) into `row`.
    fn fill_row(&self, y: usize, row: &mut [Self::T]);
}

impl<T: Cost> CostRows for Volume<T> {
    type T = T;
    fn dims(&self) -> (usize, usize, usize) {
        (self.width, self.height, self.ndisp)
    }
    fn offset(&self) -> u32 {
        self.offset
    }
    fn fill_row(&self, y: usize, row: &mut [T]) {
        row.copy_from_slice(self.row(y));
    }
}

impl<R: CostRows + ?Sized> CostRows for &R {
    type T = R::T;
    fn dims(&self) -> (usize, usize, usize) {
        (**self).dims()
    }
    fn offset(&self) -> u32 {
        (**self).offset()
    }
    fn fill_row(&self, y: usize, row: &mut [R::T]) {
        (**self).fill_row(y, row)
    }
}

/// The right-reference view of a left-reference raw volume: `R(x_r, d) = L(x_r + d, d)`
/// (MAX_COST where x_r + d leaves the image).
pub struct RightView<'a, R: ?Sized>(pub &'a R);

/// The cost of a disparity that leaves the image: `cost::MAX_COST` (not imported, so that `cost`,
/// which implements [`CostRows`], is the only one of the two modules that uses the other).
const MAX_COST: u8 = u8::MAX;

/// Row `src` of a left-reference volume re-indexed to the right image.
pub fn right_row(src: &[u8], w: usize, n: usize, row: &mut [u8]) {
    for xr in 0..w {
        for d in 0..n {
            row[xr * n + d] = if xr + d < w {
                src[(xr + d) * n + d]
            } else {
                MAX_COST
            };
        }
    }
}

impl<R: CostRows<T = u8> + ?Sized> CostRows for RightView<'_, R> {
    type T = u8;
    fn dims(&self) -> (usize, usize, usize) {
        self.0.dims()
    }
    fn offset(&self) -> u32 {
        self.0.offset()
    }
    fn fill_row(&self, y: usize, row: &mut [u8]) {
        let (w, _, n) = self.0.dims();
        let mut src = vec![0u8; w * n];
        self.0.fill_row(y, &mut src);
        right_row(&src, w, n, row);
    }
}

/// Every row of a source, filled in parallel into a volume (buffer from the pool).
pub fn materialise<R: CostRows + ?Sized>(src: &R) -> Volume<R::T>
where
    R::T: super::volume::pool::Pooled,
{
    use rayon::prelude::*;
    let (w, h, n) = src.dims();
    // Every element is written by `fill_row`.
    let mut data: Vec<R::T> = super::volume::pool::take(w * h * n);
    data.par_chunks_mut((w * n).max(1))
        .enumerate()
        .for_each(|(y, row)| src.fill_row(y, row));
    Volume {
        width: w,
        height: h,
        ndisp: n,
        offset: src.offset(),
        data,
    }
}
