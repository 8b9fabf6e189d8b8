//! The learned S³ confidence model (paper §3.2): the network shape, writing it as ONNX, the
//! synthetic training scenes and (feature `train`) the recipe. The contract both training and
//! inference follow is [`crate::model`].

pub mod arch;
#[cfg(feature = "train")]
pub mod conv;
#[cfg(feature = "train")]
pub mod data;
pub mod onnx;
#[cfg(feature = "train")]
pub mod points;
#[cfg(feature = "train")]
pub mod sample;
pub mod synth;
#[cfg(feature = "train")]
pub mod train;
