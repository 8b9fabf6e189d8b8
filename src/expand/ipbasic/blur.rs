//! IP-Basic's blurs: the 5×5 median, the bilateral filter (OpenCV's, with its look-up tables)
//! and the 5×5 Gaussian, all on the valid pixels of a plane.

use rayon::prelude::*;

use super::plane::{NONE, Plane, Px};

/// The 5×5 median with replicated borders (OpenCV's `medianBlur`, ksize 5), row by row on a
/// padded copy whose width is rounded up to whole chunks of lanes. On the inspector's path the
/// centre keeps its own point where its value is the median.
pub(crate) fn median5<P: Px>(p: &Plane<P>) -> Plane<P> {
    const CHUNK: usize = 8;
    let (w, h) = (p.w, p.h);
    let mut out = Plane::<P>::empty(w, h);
    if w == 0 || h == 0 {
        return out;
    }
    let wp = w.div_ceil(CHUNK) * CHUNK + 4;
    let mut pad = vec![P::make(0.0, NONE); wp * (h + 4)];
    pad.par_chunks_mut(wp).enumerate().for_each(|(yy, row)| {
        let y = (yy as isize - 2).clamp(0, h as isize - 1) as usize;
        let src = &p.d[y * w..(y + 1) * w];
        row[2..2 + w].copy_from_slice(src);
        row[..2].fill(src[0]);
        row[2 + w..].fill(src[w - 1]);
    });
    out.d.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        P::median_row(&pad[y * wp..(y + 5) * wp], wp, row);
        if P::TRACK {
            for (x, o) in row.iter_mut().enumerate() {
                let c = p.d[y * w + x];
                if c.v() == o.v() {
                    *o = c;
                }
            }
        }
    });
    out
}

/// OpenCV's BORDER_REFLECT_101: …, 2, 1 | 0, 1, 2, … n−1 | n−2, ….
pub(super) fn reflect101(i: isize, n: usize) -> usize {
    if n == 1 {
        return 0;
    }
    let n = n as isize;
    let mut i = i;
    while i < 0 || i >= n {
        i = if i < 0 { -i } else { 2 * n - 2 - i };
    }
    i as usize
}

/// `p`'s values with a border of `r` pixels on every side, reflect-101.
fn padded<P: Px>(p: &Plane<P>, r: usize) -> (Vec<f32>, usize) {
    let pw = p.w + 2 * r;
    let mut out = vec![0f32; pw * (p.h + 2 * r)];
    out.par_chunks_mut(pw).enumerate().for_each(|(yy, row)| {
        let y = reflect101(yy as isize - r as isize, p.h);
        let src = &p.d[y * p.w..(y + 1) * p.w];
        for (o, q) in row[r..r + p.w].iter_mut().zip(src) {
            *o = q.v();
        }
        for xx in (0..r).chain(r + p.w..pw) {
            row[xx] = src[reflect101(xx as isize - r as isize, p.w)].v();
        }
    });
    (out, pw)
}

/// OpenCV's float bilateral filter (`bilateralFilter`, d = 5, border reflect-101): the space
/// weights over the disc of radius 2 without the centre, the colour weight from a 4096-bin
/// look-up table over the image's range, linearly interpolated, and the centre with weight 1.
/// On the inspector's path a pixel that had no point takes the point of its heaviest neighbour.
pub(crate) fn bilateral<P: Px>(p: &Plane<P>, sigma_color: f64, sigma_space: f64) -> Plane<P> {
    let (w, h) = (p.w, p.h);
    let (lo, hi) = p
        .d
        .par_iter()
        .map(|q| (q.v(), q.v()))
        .reduce(
            || (f32::INFINITY, f32::NEG_INFINITY),
            |a, b| (a.0.min(b.0), a.1.max(b.1)),
        );
    if !(hi - lo).is_finite() || (hi - lo).abs() < f32::EPSILON {
        return p.clone();
    }
    let radius = 2isize;
    let gauss_color = -0.5 / (sigma_color * sigma_color);
    let gauss_space = -0.5 / (sigma_space * sigma_space);
    let scale_index = BINS as f32 / (hi - lo);
    let mut lut = Box::new([0f32; BINS + 2]);
    let mut last = 1f32;
    for (i, e) in lut.iter_mut().enumerate() {
        if last > 0.0 {
            let val = (i as f32 / scale_index) as f64;
            *e = (val * val * gauss_color).exp() as f32;
            last = *e;
        }
    }
    let (pad, pw) = padded(p, radius as usize);
    let mut space = Vec::new();
    for dy in -radius..=radius {
        for dx in -radius..=radius {
            let r = ((dy * dy + dx * dx) as f64).sqrt();
            if r > radius as f64 || (dy == 0 && dx == 0) {
                continue;
            }
            space.push(Tap {
                dy,
                dx,
                off: dy * pw as isize + dx,
                ws: (r * r * gauss_space).exp() as f32,
            });
        }
    }
    let f = Bilateral {
        pad: &pad,
        pw,
        space: &space,
        lut: &lut,
        scale_index,
    };
    let mut out = Plane::<P>::empty(w, h);
    out.d.par_chunks_mut(w).enumerate().for_each_init(
        || vec![0f32; 2 * w],
        |acc, (y, row)| {
            f.row(y, w, acc);
            for (x, o) in row.iter_mut().enumerate() {
                let centre = pad[(y + 2) * pw + x + 2];
                let v = (acc[x] + centre) / (acc[w + x] + 1.0);
                let own = p.d[y * w + x].label();
                *o = P::make(v, if !P::TRACK || own != NONE { own } else { f.heaviest(p, x, y) });
            }
        },
    );
    out
}

/// The bilateral's colour look-up table's bins.
const BINS: usize = 1 << 12;

/// One neighbour of the bilateral's disc: its offset and space weight.
pub(crate) struct Tap {
    pub(crate) dy: isize,
    pub(crate) dx: isize,
    /// The offset in the padded map.
    pub(crate) off: isize,
    pub(crate) ws: f32,
}

/// The bilateral's padded input and weights.
pub(crate) struct Bilateral<'a> {
    pub(crate) pad: &'a [f32],
    pub(crate) pw: usize,
    pub(crate) space: &'a [Tap],
    pub(crate) lut: &'a [f32; BINS + 2],
    pub(crate) scale_index: f32,
}

impl Bilateral<'_> {
    /// A neighbour's weight: the space weight times the interpolated colour weight.
    #[inline(always)]
    fn weight(&self, val: f32, centre: f32, ws: f32) -> f32 {
        let alpha = (val - centre).abs() * self.scale_index;
        // The bin: alpha's integer part, at most BINS (alpha ≥ 0, so floor is the truncation).
        // Read from the bits of floor + 2^23, which holds the integer in its mantissa: the
        // same number as a cast, without the cast's saturation checks, which keep the loop
        // from vectorising.
        let whole = alpha.floor().min(BINS as f32);
        // (wrapping: whole ≥ 0, so the bits never fall below 2^23's; no overflow branch.)
        let idx = (whole + 8_388_608.0)
            .to_bits()
            .wrapping_sub(8_388_608f32.to_bits())
            .min(BINS as u32) as usize;
        let frac = alpha - whole;
        ws * (self.lut[idx] + frac * (self.lut[idx + 1] - self.lut[idx]))
    }

    /// Row y's weighted sums over the neighbours: `acc[..w]` Σ v·wgt, `acc[w..]` Σ wgt, each
    /// pixel's terms added in the taps' order (one pass per tap, so it vectorises).
    fn row(&self, y: usize, w: usize, acc: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2 (checked on the line above).
            unsafe { self.row_avx2(y, w, acc) };
            return;
        }
        self.row_plain(y, w, acc);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn row_avx2(&self, y: usize, w: usize, acc: &mut [f32]) {
        self.row_plain(y, w, acc);
    }

    #[inline(always)]
    fn row_plain(&self, y: usize, w: usize, acc: &mut [f32]) {
        let (sum, wsum) = acc.split_at_mut(w);
        sum.fill(0.0);
        wsum.fill(0.0);
        let base = (y + 2) * self.pw + 2;
        let centre = &self.pad[base..base + w];
        for t in self.space {
            let s = (base as isize + t.off) as usize;
            let vals = &self.pad[s..s + w];
            for (((s, ws), &v), &c) in sum.iter_mut().zip(wsum.iter_mut()).zip(vals).zip(centre) {
                let wgt = self.weight(v, c, t.ws);
                *ws += wgt;
                *s += v * wgt;
            }
        }
    }

    /// The point of pixel (x, y)'s heaviest neighbour that has one (the inspector's path).
    fn heaviest<P: Px>(&self, p: &Plane<P>, x: usize, y: usize) -> u32 {
        let (w, h) = (p.w, p.h);
        let c = ((y + 2) * self.pw + x + 2) as isize;
        let centre = self.pad[c as usize];
        let (mut heaviest, mut lab) = (0f32, NONE);
        for t in self.space {
            let wgt = self.weight(self.pad[(c + t.off) as usize], centre, t.ws);
            if wgt > heaviest {
                let j = reflect101(y as isize + t.dy, h) * w + reflect101(x as isize + t.dx, w);
                if p.d[j].label() != NONE {
                    heaviest = wgt;
                    lab = p.d[j].label();
                }
            }
        }
        lab
    }
}

/// OpenCV's 5×5 Gaussian with σ = 0 (its fixed kernel 1, 4, 6, 4, 1 / 16), rows then columns,
/// border reflect-101: the blurred values.
pub(crate) fn gaussian5<P: Px>(p: &Plane<P>) -> Vec<f32> {
    const K: [f32; 5] = [0.0625, 0.25, 0.375, 0.25, 0.0625];
    let (w, h) = (p.w, p.h);
    let (pad, pw) = padded(p, 2);
    // Rows (every padded row, so the column pass reads its border from them).
    let mut rows = vec![0f32; pw * (h + 4)];
    rows.par_chunks_mut(pw).enumerate().for_each(|(yy, r)| {
        let src = &pad[yy * pw..(yy + 1) * pw];
        for x in 0..w {
            let mut s = 0f32;
            for (k, kv) in K.iter().enumerate() {
                s += kv * src[x + k];
            }
            r[x + 2] = s;
        }
    });
    let mut out = vec![0f32; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(y, r)| {
        for (x, o) in r.iter_mut().enumerate() {
            let mut s = 0f32;
            for (k, kv) in K.iter().enumerate() {
                s += kv * rows[(y + k) * pw + x + 2];
            }
            *o = s;
        }
    });
    out
}
