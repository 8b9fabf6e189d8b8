//! `none`: the raw signal, C = 1 at the points and 0 elsewhere.

use image::RgbImage;

use super::method::NoParams;
use super::{aggregate::Accumulator, check_sizes, Common, Expander, Expansion, ExpansionId, Method, MethodInfo};
use crate::control::Control;
use crate::signal::SparseSignal;
use crate::Result;

pub struct NoExpansion;

/// `none`'s id.
pub const ID: ExpansionId = ExpansionId::declare("none");

/// `none`'s declaration.
pub struct NoneMethod;
pub static METHOD: NoneMethod = NoneMethod;

impl Method for NoneMethod {
    type Params = NoParams;
    fn info(&self) -> MethodInfo {
        MethodInfo {
            id: ID,
            label: "none",
            help: "The raw signal",
            colour: [150, 150, 150],
            key: Some('1'),
            uses_image: false,
        }
    }
    fn expander(&self, _: &Common, _: &NoParams, _: &Control) -> Result<Box<dyn Expander>> {
        Ok(Box::new(NoExpansion))
    }
    fn uses_common(&self) -> bool {
        false
    }
}

impl Expander for NoExpansion {
    fn name(&self) -> &'static str {
        ID.as_str()
    }
    fn expand(&self, image: &RgbImage, signal: &SparseSignal) -> Result<Expansion> {
        check_sizes(image, signal)?;
        let mut e = Accumulator::new(signal.width, signal.height).finish(signal, 0);
        e.patches = 0;
        Ok(e)
    }
    fn explain(
        &self,
        image: &RgbImage,
        signal: &SparseSignal,
        x: usize,
        y: usize,
    ) -> Result<super::explain::Explanation> {
        check_sizes(image, signal)?;
        Ok(super::explain::explain_single(self.name(), signal, (x, y), None))
    }
}
