//! File formats: images, disparity/depth maps, calibration, raw LiDAR.

pub mod calib;
pub mod npy;
pub mod pfm;
pub mod png16;
pub mod velodyne;

use std::path::Path;

use image::RgbImage;

use crate::{Error, Map, Result};

/// Reads a PNG/JPEG (RGB, RGBA or gray, 8 or 16 bit) as 8-bit RGB.
pub fn read_image(path: &Path) -> Result<RgbImage> {
    let bytes = std::fs::read(path).map_err(|e| Error::read(path, e))?;
    decode_image(&bytes, path)
}

/// Decodes image bytes; `path` only names the source in errors.
pub fn decode_image(bytes: &[u8], path: &Path) -> Result<RgbImage> {
    let reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| Error::format(path, format!("not an image: {e}")))?;
    if reader.format().is_none() {
        return Err(Error::format(path, "not a PNG or JPEG image"));
    }
    let img = reader
        .decode()
        .map_err(|e| Error::format(path, format!("cannot decode image: {e}")))?;
    if img.width() == 0 || img.height() == 0 {
        return Err(Error::format(path, "image has no pixels"));
    }
    Ok(img.to_rgb8())
}

/// Reads a disparity or depth map by its extension.
///
/// * `.pfm` — single-channel PFM; `inf`/NaN = invalid.
/// * `.npy` / `.npz` — f32/f64 2-D array (first array of an `.npz`); non-finite = invalid.
/// * `.png` — 16-bit or 8-bit gray: value = raw / `png_scale`, raw 0 = invalid.
///   `png_scale` defaults to 256 for 16-bit (KITTI) and 1 for 8-bit.
pub fn read_map(path: &Path, png_scale: Option<f32>) -> Result<Map> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .unwrap_or_default();
    let map = match ext.as_str() {
        "pfm" => pfm::read(path)?,
        "npy" => npy::read_npy(path)?,
        "npz" => npy::read_npz(path)?,
        "png" => png16::read(path, png_scale)?,
        other => {
            return Err(Error::format(
                path,
                format!("unknown map format '.{other}' (expected .pfm, .npy, .npz or .png)"),
            ))
        }
    };
    if map.width == 0 || map.height == 0 {
        return Err(Error::format(path, "map has no pixels"));
    }
    Ok(map)
}

/// Writes a map in the format its extension names (`.pfm`, `.npy`, `.png` as KITTI uint16).
pub fn write_map(path: &Path, map: &Map) -> Result<()> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .unwrap_or_default();
    let bytes = match ext.as_str() {
        "pfm" => pfm::encode(map),
        "npy" => npy::encode_npy(map).map_err(|e| Error::write(path, e))?,
        "png" => png16::encode(map, 256.0).map_err(|e| Error::write(path, e))?,
        other => return Err(Error::write(path, format!("unknown map format '.{other}'"))),
    };
    crate::io::write_atomic(path, &bytes)
}
