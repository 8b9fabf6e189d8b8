//! Grey-scale morphology on planes: dilation by IP-Basic's kernels (decomposed into lines and
//! crosses), closing, and taking the grown values where a rule says so.

use rayon::prelude::*;

use super::{Shape};
use super::plane::{Plane, Px};

#[inline(always)]
fn better<P: Px, const MAX: bool>(q: P, best: P) -> bool {
    if MAX {
        q.v() > best.v()
    } else {
        q.v() < best.v()
    }
}

/// Max (`MAX`) or min over a line of 2r + 1 pixels along a row (`H`) or a column, the pixels
/// outside the image ignored (OpenCV's default border for dilation and erosion). The window is
/// scanned in order (−r … −1, +1 … +r) from the centre, replacing only on a strictly better
/// value: the first maximum wins, the centre on a tie, so a value's point comes along. Each
/// offset is one pass over the row (contiguous, so it vectorises).
fn line<P: Px, const H: bool, const MAX: bool>(p: &Plane<P>, r: usize) -> Plane<P> {
    let (w, h) = (p.w, p.h);
    let mut out = p.d.clone();
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        if H {
            let src = &p.d[y * w..(y + 1) * w];
            for k in (1..=r.min(w.saturating_sub(1))).rev() {
                take_better::<P, MAX>(&mut row[k..], &src[..w - k]);
            }
            for k in 1..=r.min(w.saturating_sub(1)) {
                take_better::<P, MAX>(&mut row[..w - k], &src[k..]);
            }
        } else {
            for k in y.saturating_sub(r)..(y + r + 1).min(h) {
                if k != y {
                    take_better::<P, MAX>(row, &p.d[k * w..(k + 1) * w]);
                }
            }
        }
    });
    Plane { w, h, d: out }
}

/// `o[i] = q[i]` where `q[i]` is strictly better (written as a select, not a conditional
/// store, so that it vectorises).
#[inline(always)]
fn take_better<P: Px, const MAX: bool>(o: &mut [P], q: &[P]) {
    for (o, &q) in o.iter_mut().zip(q) {
        *o = if better::<P, MAX>(q, *o) { q } else { *o };
    }
}

/// One dilation (`MAX`) or erosion by the 3-cross in one pass: the centre, then left, right,
/// up, down, a strictly better value replacing (the same pixel and point as the larger of the
/// row and column lines of 3, the row's on a tie).
fn cross3<P: Px, const MAX: bool>(p: &Plane<P>) -> Plane<P> {
    let (w, h) = (p.w, p.h);
    let mut out = p.d.clone();
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        let src = &p.d[y * w..(y + 1) * w];
        if w > 1 {
            take_better::<P, MAX>(&mut row[1..], &src[..w - 1]);
            take_better::<P, MAX>(&mut row[..w - 1], &src[1..]);
        }
        if y > 0 {
            take_better::<P, MAX>(row, &p.d[(y - 1) * w..y * w]);
        }
        if y + 1 < h {
            take_better::<P, MAX>(row, &p.d[(y + 1) * w..(y + 2) * w]);
        }
    });
    Plane { w, h, d: out }
}

/// The larger (`MAX`) of two maps pixel by pixel (the first on a tie).
fn pick<P: Px, const MAX: bool>(mut a: Plane<P>, b: &Plane<P>) -> Plane<P> {
    a.d.par_iter_mut().zip(&b.d).for_each(|(x, &y)| {
        if better::<P, MAX>(y, *x) {
            *x = y;
        }
    });
    a
}

/// Dilation (`MAX`) or erosion by an n × n element: the square as a row then a column pass,
/// the cross as the larger of the two lines, the diamond as n / 2 dilations by the 3-cross
/// (its Minkowski sum; inside a rectangle each offset is reached without leaving it).
fn morph<P: Px, const MAX: bool>(p: &Plane<P>, shape: Shape, n: usize) -> Plane<P> {
    let r = n / 2;
    match shape {
        Shape::Full => line::<P, false, MAX>(&line::<P, true, MAX>(p, r), r),
        Shape::Cross => pick::<P, MAX>(line::<P, true, MAX>(p, r), &line::<P, false, MAX>(p, r)),
        Shape::Diamond => {
            let mut d = p.clone();
            for _ in 0..r {
                d = cross3::<P, MAX>(&d);
            }
            d
        }
    }
}

pub(crate) fn dilate<P: Px>(p: &Plane<P>, shape: Shape, n: usize) -> Plane<P> {
    morph::<P, true>(p, shape, n)
}

/// The 5×5 closing (dilation, then erosion).
pub(crate) fn close5<P: Px>(p: &Plane<P>) -> Plane<P> {
    morph::<P, false>(&dilate(p, Shape::Full, 5), Shape::Full, 5)
}

/// Sets `d` to `grown` where `pick(i)`.
pub(crate) fn take_where<P: Px>(d: &mut Plane<P>, grown: &Plane<P>, pick: impl Fn(usize) -> bool + Sync) {
    d.d.par_iter_mut().enumerate().for_each(|(i, v)| {
        if pick(i) {
            *v = grown.d[i];
        }
    });
}


