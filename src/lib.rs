//! superdense — sparse depth signal expansion (S³, CVPR 2021) as a library.
//!
//! Data flows one way:
//! [`scene`] → [`signal`] → [`expand`] → [`guide`] → [`metrics`] / [`export`],
//! tied together by [`pipeline`]; [`dataset`] and [`evaluate`] run it over whole datasets.
//! Nothing here depends on a GUI.

// `!(x > 0.0)` is how NaN is rejected together with the bad values; index loops over several
// parallel pixel arrays read clearer than zipped iterators.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]

#[cfg(feature = "gui")]
pub mod app;
pub mod build_info;
pub mod cli;
pub mod control;
pub mod dataset;
pub mod error;
pub mod evaluate;
pub mod expand;
pub mod export;
pub mod fuzz;
pub mod guide;
pub mod io;
pub mod learn;
pub mod map;
pub mod metrics;
pub mod model;
pub mod pipeline;
pub mod registry;
pub mod report;
pub mod scene;
pub mod signal;
pub mod simd;
pub mod stereo;
pub mod sweep;
#[doc(hidden)]
pub mod testing;
pub mod views;

pub use error::{Error, Result};
pub use map::Map;
