//! A dense grid of `f32` values where `NaN` marks an invalid pixel.
//! Used for ground truth, sparse signals, expanded maps, confidence and estimates.

/// Row-major `width × height` values; `NaN` = invalid / no value.
#[derive(Clone, Debug, PartialEq)]
pub struct Map {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

impl Map {
    /// A map filled with `value`.
    pub fn filled(width: usize, height: usize, value: f32) -> Self {
        Map {
            width,
            height,
            data: vec![value; width * height],
        }
    }

    /// A map where every pixel is invalid.
    pub fn invalid(width: usize, height: usize) -> Self {
        Self::filled(width, height, f32::NAN)
    }

    /// Builds a map from raw values, turning every non-finite value into `NaN`.
    pub fn from_values(width: usize, height: usize, mut data: Vec<f32>) -> Self {
        debug_assert_eq!(data.len(), width * height);
        for v in &mut data {
            if !v.is_finite() {
                *v = f32::NAN;
            }
        }
        Map {
            width,
            height,
            data,
        }
    }

    #[inline]
    pub fn idx(&self, x: usize, y: usize) -> usize {
        y * self.width + x
    }

    #[inline]
    pub fn get(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.width + x]
    }

    #[inline]
    pub fn set(&mut self, x: usize, y: usize, v: f32) {
        let i = self.idx(x, y);
        self.data[i] = v;
    }

    #[inline]
    pub fn is_valid_at(&self, i: usize) -> bool {
        !self.data[i].is_nan()
    }

    pub fn len(&self) -> usize {
        self.data.len()
    }

    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    pub fn count_valid(&self) -> usize {
        self.data.iter().filter(|v| !v.is_nan()).count()
    }

    /// Smallest and largest valid value, if any.
    pub fn valid_range(&self) -> Option<(f32, f32)> {
        let mut it = self.data.iter().copied().filter(|v| !v.is_nan());
        let first = it.next()?;
        Some(it.fold((first, first), |(lo, hi), v| (lo.min(v), hi.max(v))))
    }

    pub fn same_size(&self, other: &Map) -> bool {
        self.width == other.width && self.height == other.height
    }

    /// Applies `f` to every valid value.
    pub fn map_valid(&self, f: impl Fn(f32) -> f32) -> Map {
        let data = self
            .data
            .iter()
            .map(|&v| if v.is_nan() { v } else { f(v) })
            .collect();
        Map::from_values(self.width, self.height, data)
    }

    /// Nearest-neighbour resampling to `width × height` (keeps invalid pixels invalid,
    /// never blends a valid with an invalid value).
    pub fn resize_nearest(&self, width: usize, height: usize) -> Map {
        let mut out = Map::invalid(width, height);
        if self.width == 0 || self.height == 0 {
            return out;
        }
        let sx = self.width as f64 / width as f64;
        let sy = self.height as f64 / height as f64;
        for y in 0..height {
            let src_y = (((y as f64 + 0.5) * sy) as usize).min(self.height - 1);
            for x in 0..width {
                let src_x = (((x as f64 + 0.5) * sx) as usize).min(self.width - 1);
                out.data[y * width + x] = self.get(src_x, src_y);
            }
        }
        out
    }

    /// Resampling of a *sparse* map: every valid point moves to its scaled pixel, so no point is
    /// lost to sampling when the map shrinks (when two points land on one pixel the first wins).
    pub fn resize_sparse(&self, width: usize, height: usize) -> Map {
        let mut out = Map::invalid(width, height);
        let sx = width as f64 / self.width.max(1) as f64;
        let sy = height as f64 / self.height.max(1) as f64;
        for y in 0..self.height {
            for x in 0..self.width {
                let v = self.get(x, y);
                if v.is_nan() {
                    continue;
                }
                let nx = (((x as f64 + 0.5) * sx) as usize).min(width.saturating_sub(1));
                let ny = (((y as f64 + 0.5) * sy) as usize).min(height.saturating_sub(1));
                let i = ny * width + nx;
                if out.data[i].is_nan() {
                    out.data[i] = v;
                }
            }
        }
        out
    }
}

/// Grows a 4-connected region from `start` over a `width × height` grid: `join(from, to)` decides
/// whether pixel index `to` joins from its neighbour `from` (and marks it, so it is not visited
/// twice). `region` is cleared and receives the region's pixel indices, `start` first. Used by
/// SLIC's connectivity enforcement and the stereo speckle filter.
pub fn flood_fill4(
    width: usize,
    height: usize,
    start: usize,
    region: &mut Vec<usize>,
    mut join: impl FnMut(usize, usize) -> bool,
) {
    region.clear();
    region.push(start);
    let mut head = 0;
    while head < region.len() {
        let i = region[head];
        head += 1;
        let (x, y) = (i % width, i / width);
        let neighbours = [
            (x > 0).then(|| i - 1),
            (x + 1 < width).then(|| i + 1),
            (y > 0).then(|| i - width),
            (y + 1 < height).then(|| i + width),
        ];
        for j in neighbours.into_iter().flatten() {
            if join(i, j) {
                region.push(j);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_finite_becomes_invalid() {
        let m = Map::from_values(2, 1, vec![f32::INFINITY, 1.0]);
        assert!(m.get(0, 0).is_nan());
        assert_eq!(m.count_valid(), 1);
        assert_eq!(m.valid_range(), Some((1.0, 1.0)));
    }

    #[test]
    fn sparse_resize_keeps_points() {
        let mut m = Map::invalid(10, 10);
        m.set(1, 1, 5.0);
        m.set(8, 9, 7.0);
        let r = m.resize_sparse(5, 5);
        assert_eq!(r.count_valid(), 2);
        assert_eq!(r.get(0, 0), 5.0);
        assert_eq!(r.get(4, 4), 7.0);
    }

    #[test]
    fn flood_fill_stays_in_its_region() {
        // 4×2: a region of 1s with a diagonal-only neighbour that must not join.
        let v = [1, 1, 0, 0, 0, 0, 1, 1];
        let mut seen = [false; 8];
        seen[0] = true;
        let mut region = Vec::new();
        flood_fill4(4, 2, 0, &mut region, |_, j| {
            let ok = !seen[j] && v[j] == 1;
            seen[j] |= ok;
            ok
        });
        assert_eq!(region, vec![0, 1]);
    }

    #[test]
    fn nearest_resize_doubles() {
        let m = Map::from_values(2, 1, vec![1.0, f32::NAN]);
        let r = m.resize_nearest(4, 2);
        assert_eq!(r.get(0, 1), 1.0);
        assert_eq!(r.get(1, 0), 1.0);
        assert!(r.get(2, 0).is_nan());
    }
}
