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
    Ok(decode_checked(bytes, path, None)?.to_rgb8())
}

/// How many pixels one byte of a file can hold at most, with margin: deflate (PNG) expands at
/// most 1032:1, and a JPEG needs a few bits per 8×8 block. A header that claims more pixels
/// than its file can hold is refused before anything is allocated for them.
const MAX_PIXELS_PER_BYTE: u64 = 1100;

/// Decodes a PNG or JPEG (`format`, or guessed from the bytes) after checking that its claimed
/// size fits the file and, for a JPEG, that its last scan is complete (the decoder would fill a
/// cut-off file's missing part with gray and report nothing).
pub(crate) fn decode_checked(
    bytes: &[u8],
    path: &Path,
    format: Option<image::ImageFormat>,
) -> Result<image::DynamicImage> {
    let reader = |what: &str| -> Result<image::ImageReader<std::io::Cursor<&[u8]>>> {
        let mut r = image::ImageReader::new(std::io::Cursor::new(bytes));
        match format {
            Some(f) => r.set_format(f),
            None => {
                r = r
                    .with_guessed_format()
                    .map_err(|e| Error::format(path, format!("not an image: {e}")))?;
            }
        }
        match r.format() {
            Some(image::ImageFormat::Png | image::ImageFormat::Jpeg) => Ok(r),
            _ => Err(Error::format(path, format!("not a PNG or JPEG {what}"))),
        }
    };
    let what = if format.is_some() { "map" } else { "image" };
    let r = reader(what)?;
    let jpeg = r.format() == Some(image::ImageFormat::Jpeg);
    let (w, h) = r
        .into_dimensions()
        .map_err(|e| Error::format(path, format!("cannot decode {what}: {e}")))?;
    if w == 0 || h == 0 {
        return Err(Error::format(path, format!("{what} has no pixels")));
    }
    let pixels = u64::from(w) * u64::from(h);
    let room = (bytes.len() as u64).saturating_mul(MAX_PIXELS_PER_BYTE);
    if pixels > room {
        return Err(Error::format(
            path,
            format!(
                "its header claims {w}x{h} pixels, more than {} bytes can hold (truncated or \
                 corrupt)",
                bytes.len()
            ),
        ));
    }
    if jpeg && !jpeg_is_complete(bytes) {
        return Err(Error::format(
            path,
            "JPEG is truncated: its last scan has no end-of-image marker (the file was cut off)",
        ));
    }
    reader(what)?
        .decode()
        .map_err(|e| Error::format(path, format!("cannot decode {what}: {e}")))
}

/// True when an end-of-image marker (FF D9) follows the last start-of-scan (FF DA). Inside
/// entropy-coded data a 0xFF byte is always followed by 0x00 or a restart marker, so neither
/// marker appears there by chance; an EXIF thumbnail's own EOI precedes the main scans.
fn jpeg_is_complete(bytes: &[u8]) -> bool {
    let last_sos = bytes.windows(2).rposition(|w| w == [0xFF, 0xDA]);
    match last_sos {
        Some(i) => bytes[i..].windows(2).any(|w| w == [0xFF, 0xD9]),
        None => false,
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_left() -> Vec<u8> {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/sample/motorcycle_left.png");
        std::fs::read(p).unwrap()
    }

    /// A JPEG cut off anywhere in its scan is refused; the whole file and one with bytes after
    /// its end marker load.
    #[test]
    fn a_truncated_jpeg_is_refused() {
        let img = decode_image(&sample_left(), Path::new("l.png")).unwrap();
        let mut jpg = Vec::new();
        image::DynamicImage::ImageRgb8(img)
            .write_to(
                &mut std::io::Cursor::new(&mut jpg),
                image::ImageFormat::Jpeg,
            )
            .unwrap();
        assert!(decode_image(&jpg, Path::new("l.jpg")).is_ok());
        let mut trailing = jpg.clone();
        trailing.extend_from_slice(b"\0\0trailer");
        assert!(decode_image(&trailing, Path::new("l.jpg")).is_ok());
        for cut in [jpg.len() / 4, jpg.len() / 2, jpg.len() - 2] {
            let e = decode_image(&jpg[..cut], Path::new("cut.jpg")).unwrap_err();
            let t = e.to_string();
            assert!(t.contains("cut.jpg") && t.contains("truncated"), "{t}");
        }
    }

    /// CRC-32 of a PNG chunk (type + data), bit by bit: only this test writes a chunk by hand.
    fn crc32(bytes: &[u8]) -> u32 {
        let mut c = 0xFFFF_FFFFu32;
        for &b in bytes {
            c ^= u32::from(b);
            for _ in 0..8 {
                c = if c & 1 == 1 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
        }
        !c
    }

    /// A PNG whose header claims far more pixels than its bytes can hold is refused before
    /// anything is allocated for them, as an image and as a map.
    #[test]
    fn a_png_header_that_claims_too_many_pixels_is_refused() {
        let png = sample_left();
        // IHDR: 8-byte signature, length, "IHDR", width, height, …; its CRC after 13 bytes.
        let mut lie = png.clone();
        lie[16..20].copy_from_slice(&60_000u32.to_be_bytes());
        lie[20..24].copy_from_slice(&50_000u32.to_be_bytes());
        let crc = crc32(&lie[12..29]);
        lie[29..33].copy_from_slice(&crc.to_be_bytes());
        let e = decode_image(&lie, Path::new("big.png"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("big.png") && e.contains("60000x50000"), "{e}");
        let e = png16::decode(&lie, Path::new("big.png"), None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("60000x50000"), "{e}");
        // The same file with its own header loads.
        assert_eq!(decode_image(&png, Path::new("l.png")).unwrap().width(), 741);
    }
}
