//! Pictures, maps, tables and reports on disk.

pub mod colormap;
pub mod composite;
pub mod confidence;
pub mod figure;
pub mod plot;
#[cfg(feature = "rerun")]
pub mod recording;
pub mod table;

use std::path::Path;

pub use crate::io::{write_atomic, Staging};
use crate::{Error, Result};

/// Encodes an RGB image as PNG and writes it atomically.
pub fn write_png(path: &Path, img: &image::RgbImage) -> Result<()> {
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .map_err(|e| Error::write(path, e))?;
    write_atomic(path, &out.into_inner())
}
