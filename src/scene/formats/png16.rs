//! Disparity/depth as gray PNG: value = raw / scale, raw 0 = invalid.
//! 16-bit with scale 256 is the KITTI format.

use std::path::Path;

use image::{DynamicImage, ImageBuffer, Luma};

use crate::{Error, Map, Result};

/// Reads a map: 16-bit or 8-bit gray, or RGB with three equal channels (read as 8-bit gray).
pub fn read(path: &Path, scale: Option<f32>) -> Result<Map> {
    let bytes = std::fs::read(path).map_err(|e| Error::read(path, e))?;
    decode(&bytes, path, scale)
}

/// Decodes PNG map bytes; `path` names them in errors.
pub fn decode(bytes: &[u8], path: &Path, scale: Option<f32>) -> Result<Map> {
    let img = super::decode_checked(bytes, path, Some(image::ImageFormat::Png))?;
    let (w, h) = (img.width() as usize, img.height() as usize);
    let (raw, default_scale): (Vec<f32>, f32) = match img {
        DynamicImage::ImageLuma16(b) => (b.into_raw().into_iter().map(f32::from).collect(), 256.0),
        DynamicImage::ImageLuma8(b) => (b.into_raw().into_iter().map(f32::from).collect(), 1.0),
        // Some datasets store a gray map as RGB with three equal channels (Middlebury 2001's
        // tsukuba); a map whose channels differ is a picture, not a map.
        DynamicImage::ImageRgb8(b) => {
            let px: Vec<[u8; 3]> = b.pixels().map(|p| p.0).collect();
            if let Some(i) = px.iter().position(|p| p[0] != p[1] || p[1] != p[2]) {
                return Err(Error::format(
                    path,
                    format!(
                        "a disparity/depth PNG must be gray; this one is RGB and its channels \
                         differ at pixel ({}, {})",
                        i % w,
                        i / w
                    ),
                ));
            }
            (px.into_iter().map(|p| f32::from(p[0])).collect(), 1.0)
        }
        other => {
            return Err(Error::format(
                path,
                format!(
                    "a disparity/depth PNG must be one gray channel (8 or 16 bit), found {:?}",
                    other.color()
                ),
            ))
        }
    };
    let scale = scale.unwrap_or(default_scale);
    if !(scale.is_finite() && scale > 0.0) {
        return Err(Error::input(
            "PNG map scale",
            "must be a positive number (--gt-scale, --sparse-scale)",
        ));
    }
    let data = raw
        .into_iter()
        .map(|r| if r == 0.0 { f32::NAN } else { r / scale })
        .collect();
    Ok(Map::from_values(w, h, data))
}

/// Encodes as 16-bit gray PNG with `raw = round(value * scale)`, invalid = 0.
pub fn encode(map: &Map, scale: f32) -> std::result::Result<Vec<u8>, String> {
    let raw: Vec<u16> = map
        .data
        .iter()
        .map(|&v| {
            if v.is_nan() {
                0
            } else {
                (v * scale).round().clamp(1.0, 65535.0) as u16
            }
        })
        .collect();
    let buf: ImageBuffer<Luma<u16>, Vec<u16>> =
        ImageBuffer::from_raw(map.width as u32, map.height as u32, raw)
            .ok_or("map size does not match its data")?;
    let mut out = std::io::Cursor::new(Vec::new());
    DynamicImage::ImageLuma16(buf)
        .write_to(&mut out, image::ImageFormat::Png)
        .map_err(|e| e.to_string())?;
    Ok(out.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kitti_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("d.png");
        let m = Map::from_values(2, 2, vec![10.5, f32::NAN, 0.25, 200.0]);
        std::fs::write(&p, encode(&m, 256.0).unwrap()).unwrap();
        let back = read(&p, None).unwrap();
        assert_eq!(back.get(0, 0), 10.5);
        assert!(back.get(1, 0).is_nan());
        assert_eq!(back.get(0, 1), 0.25);
        assert_eq!(back.get(1, 1), 200.0);
    }

    #[test]
    fn colour_png_is_rejected() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("c.png");
        let mut img = image::RgbImage::from_pixel(2, 2, image::Rgb([40, 40, 40]));
        img.save(&p).unwrap();
        // Three equal channels: a gray map stored as RGB (Middlebury 2001's tsukuba).
        let gray = read(&p, Some(8.0)).unwrap();
        assert_eq!(gray.get(1, 1), 5.0);
        img.put_pixel(1, 1, image::Rgb([40, 41, 40]));
        img.save(&p).unwrap();
        let e = read(&p, None).unwrap_err().to_string();
        assert!(
            e.contains("c.png") && e.contains("gray") && e.contains("(1, 1)"),
            "{e}"
        );
    }
}
