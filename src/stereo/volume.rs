//! A cost volume: `height × width × ndisp`, disparity innermost.

/// Row-major volume, `data[(y * width + x) * ndisp + d]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Volume<T> {
    pub width: usize,
    pub height: usize,
    pub ndisp: usize,
    pub data: Vec<T>,
}

impl<T: Copy> Volume<T> {
    pub fn filled(width: usize, height: usize, ndisp: usize, v: T) -> Self {
        Volume { width, height, ndisp, data: vec![v; width * height * ndisp] }
    }

    /// The cost curve c(d) at a pixel.
    #[inline]
    pub fn at(&self, x: usize, y: usize) -> &[T] {
        let o = (y * self.width + x) * self.ndisp;
        &self.data[o..o + self.ndisp]
    }

    /// One image row of the volume: `width × ndisp` values.
    #[inline]
    pub fn row(&self, y: usize) -> &[T] {
        let n = self.width * self.ndisp;
        &self.data[y * n..(y + 1) * n]
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.data.len() * std::mem::size_of::<T>()
    }
}
