//! `none`: the raw signal, C = 1 at the points and 0 elsewhere.

use image::RgbImage;

use super::{aggregate::Accumulator, check_sizes, Expander, Expansion};
use crate::signal::SparseSignal;
use crate::Result;

pub struct NoExpansion;

impl Expander for NoExpansion {
    fn name(&self) -> &'static str {
        "none"
    }
    fn expand(&self, image: &RgbImage, signal: &SparseSignal) -> Result<Expansion> {
        check_sizes(image, signal)?;
        let mut e = Accumulator::new(signal.width, signal.height).finish(signal, 0);
        e.patches = 0;
        Ok(e)
    }
}
