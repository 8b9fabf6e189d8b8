//! Portable Float Map: `Pf` header, width height, scale (negative = little-endian),
//! rows stored bottom-to-top. `inf` and NaN are invalid.

use std::path::Path;

use crate::{Error, Map, Result};

pub fn read(path: &Path) -> Result<Map> {
    let bytes = std::fs::read(path).map_err(|e| Error::read(path, e))?;
    decode(&bytes).map_err(|reason| Error::format(path, reason))
}

/// Parses the next whitespace-delimited header token.
fn token<'a>(bytes: &'a [u8], pos: &mut usize) -> Result<&'a str, String> {
    while *pos < bytes.len() && bytes[*pos].is_ascii_whitespace() {
        *pos += 1;
    }
    let start = *pos;
    while *pos < bytes.len() && !bytes[*pos].is_ascii_whitespace() {
        *pos += 1;
    }
    if start == *pos {
        return Err("PFM header is truncated".into());
    }
    std::str::from_utf8(&bytes[start..*pos]).map_err(|_| "PFM header is not text".to_string())
}

pub fn decode(bytes: &[u8]) -> Result<Map, String> {
    let mut pos = 0;
    let magic = token(bytes, &mut pos)?;
    let channels = match magic {
        "Pf" => 1,
        "PF" => 3,
        _ => return Err(format!("not a PFM file (magic '{magic}')")),
    };
    let width: usize = token(bytes, &mut pos)?
        .parse()
        .map_err(|_| "PFM width is not a number".to_string())?;
    let height: usize = token(bytes, &mut pos)?
        .parse()
        .map_err(|_| "PFM height is not a number".to_string())?;
    let scale: f32 = token(bytes, &mut pos)?
        .parse()
        .map_err(|_| "PFM scale is not a number".to_string())?;
    if scale == 0.0 || !scale.is_finite() {
        return Err("PFM scale must be a non-zero number".into());
    }
    // Exactly one whitespace byte separates the header from the data.
    pos += 1;
    let little = scale < 0.0;
    let n = width
        .checked_mul(height)
        .and_then(|n| n.checked_mul(channels))
        .ok_or("PFM size overflows")?;
    let need = n.checked_mul(4).ok_or("PFM size overflows")?;
    let data = bytes.get(pos..).unwrap_or(&[]);
    if data.len() < need {
        return Err(format!(
            "PFM data is truncated: {} bytes for {width}x{height}x{channels}, need {need}",
            data.len()
        ));
    }
    let mut values = vec![f32::NAN; width * height];
    for row in 0..height {
        // Row 0 in the file is the bottom row of the image.
        let y = height - 1 - row;
        for x in 0..width {
            let o = ((row * width + x) * channels) * 4;
            let b = [data[o], data[o + 1], data[o + 2], data[o + 3]];
            let v = if little {
                f32::from_le_bytes(b)
            } else {
                f32::from_be_bytes(b)
            };
            values[y * width + x] = v;
        }
    }
    Ok(Map::from_values(width, height, values))
}

/// Encodes as little-endian single-channel PFM; invalid pixels are written as `inf`.
pub fn encode(map: &Map) -> Vec<u8> {
    let mut out = format!("Pf\n{} {}\n-1.0\n", map.width, map.height).into_bytes();
    out.reserve(map.len() * 4);
    for row in 0..map.height {
        let y = map.height - 1 - row;
        for x in 0..map.width {
            let v = map.get(x, y);
            let v = if v.is_nan() { f32::INFINITY } else { v };
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_keeps_values_and_orientation() {
        let m = Map::from_values(3, 2, vec![1.0, 2.0, f32::NAN, 4.0, 5.5, 6.0]);
        let back = decode(&encode(&m)).unwrap();
        assert_eq!(back.width, 3);
        assert_eq!(back.get(0, 0), 1.0);
        assert_eq!(back.get(1, 1), 5.5);
        assert!(back.get(2, 0).is_nan());
    }

    #[test]
    fn big_endian_is_read() {
        let mut b = b"Pf\n1 2\n1.0\n".to_vec();
        b.extend_from_slice(&3.0f32.to_be_bytes()); // bottom row
        b.extend_from_slice(&7.0f32.to_be_bytes()); // top row
        let m = decode(&b).unwrap();
        assert_eq!(m.get(0, 0), 7.0);
        assert_eq!(m.get(0, 1), 3.0);
    }

    #[test]
    fn truncated_is_an_error() {
        let mut b = encode(&Map::filled(4, 4, 1.0));
        b.truncate(b.len() - 3);
        assert!(decode(&b).unwrap_err().contains("truncated"));
        assert!(decode(b"P6\n1 1\n255\n").is_err());
    }
}
