//! NumPy `.npy` / `.npz` maps (f32 or f64, 2-D; non-finite = invalid), through `ndarray-npy`.

use std::fs::File;
use std::path::Path;

use ndarray::Array2;
use ndarray_npy::{ReadNpyExt, WriteNpyExt};

use crate::{Error, Map, Result};

fn from_array(a: Array2<f32>) -> Map {
    let (h, w) = a.dim();
    Map::from_values(w, h, a.iter().copied().collect())
}

/// Reads a 2-D f32 or f64 `.npy`.
pub fn read_npy(path: &Path) -> Result<Map> {
    let bytes = std::fs::read(path).map_err(|e| Error::read(path, e))?;
    decode_npy(&bytes, path)
}

/// Checks that `.npy` bytes hold as much data as their header declares, before anything is
/// allocated for it (a header may claim any shape).
fn check_npy_size(bytes: &[u8]) -> std::result::Result<(), String> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err("not a .npy array (no NUMPY magic)".into());
    }
    let (len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        _ if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        _ => return Err(".npy header is truncated".into()),
    };
    let header = bytes
        .get(start..start + len)
        .and_then(|h| std::str::from_utf8(h).ok())
        .ok_or(".npy header is truncated")?;
    let item: usize = match header
        .split("'descr':")
        .nth(1)
        .and_then(|r| r.split('\'').nth(1))
    {
        Some(d) if d.ends_with("f4") => 4,
        Some(d) if d.ends_with("f8") => 8,
        Some(d) => return Err(format!("dtype '{d}' is not f32 or f64")),
        None => return Err(".npy header has no 'descr'".into()),
    };
    let shape = header
        .split("'shape':")
        .nth(1)
        .and_then(|r| r.split('(').nth(1))
        .and_then(|r| r.split(')').next())
        .ok_or(".npy header has no 'shape'")?;
    let dims: Vec<usize> = shape
        .split(',')
        .map(str::trim)
        .filter(|t| !t.is_empty())
        .map(|t| {
            t.parse::<usize>()
                .map_err(|_| format!("shape entry '{t}' is not a size"))
        })
        .collect::<std::result::Result<_, _>>()?;
    if dims.len() != 2 {
        return Err(format!(
            "array has {} dimensions, a map needs 2",
            dims.len()
        ));
    }
    let need = dims
        .iter()
        .try_fold(item, |acc, &d| acc.checked_mul(d))
        .ok_or("declared shape overflows")?;
    let have = bytes.len() - start - len;
    if have < need {
        return Err(format!(
            "truncated: shape ({}, {}) needs {need} bytes of data, the file holds {have}",
            dims[0], dims[1]
        ));
    }
    Ok(())
}

/// Decodes `.npy` bytes; `path` names them in errors.
pub fn decode_npy(bytes: &[u8], path: &Path) -> Result<Map> {
    check_npy_size(bytes).map_err(|r| Error::format(path, r))?;
    if let Ok(a) = Array2::<f32>::read_npy(std::io::Cursor::new(bytes)) {
        return Ok(from_array(a));
    }
    match Array2::<f64>::read_npy(std::io::Cursor::new(bytes)) {
        Ok(a) => Ok(from_array(a.mapv(|v| v as f32))),
        Err(e) => Err(Error::format(
            path,
            format!("not a 2-D f32/f64 .npy array: {e}"),
        )),
    }
}

/// Reads the first array of an `.npz` (compressed or not).
pub fn read_npz(path: &Path) -> Result<Map> {
    let file = File::open(path).map_err(|e| Error::read(path, e))?;
    decode_npz(file, path)
}

/// Largest array an `.npz` entry may unpack to (the declared size is checked before reading).
const MAX_NPZ_ENTRY: u64 = 2 << 30;

/// Reads the first array (by name) of an `.npz` from any seekable reader; `path` names it in
/// errors.
pub fn decode_npz<R: std::io::Read + std::io::Seek>(reader: R, path: &Path) -> Result<Map> {
    let mut zip = zip::ZipArchive::new(reader)
        .map_err(|e| Error::format(path, format!("not an .npz archive: {e}")))?;
    let mut names: Vec<String> = zip
        .file_names()
        .filter(|n| n.ends_with(".npy"))
        .map(String::from)
        .collect();
    names.sort();
    let name = names
        .first()
        .cloned()
        .ok_or_else(|| Error::format(path, ".npz archive holds no array"))?;
    let mut entry = zip
        .by_name(&name)
        .map_err(|e| Error::format(path, format!("array '{name}': {e}")))?;
    if entry.size() > MAX_NPZ_ENTRY {
        return Err(Error::format(
            path,
            format!(
                "array '{name}' unpacks to {} bytes (at most {MAX_NPZ_ENTRY})",
                entry.size()
            ),
        ));
    }
    // The declared size may lie: reserve no more than the compressed bytes can expand to
    // (deflate: at most 1032:1), and read no more than declared.
    let room = entry
        .compressed_size()
        .saturating_mul(1032)
        .saturating_add(1 << 16);
    let declared = entry.size();
    let mut bytes = Vec::with_capacity(declared.min(room) as usize);
    std::io::Read::read_to_end(&mut std::io::Read::take(&mut entry, declared), &mut bytes)
        .map_err(|e| Error::format(path, format!("array '{name}': {e}")))?;
    decode_npy(&bytes, &path.join(&name))
}

/// Encodes a map as a 2-D f32 `.npy` (invalid = NaN).
pub fn encode_npy(map: &Map) -> std::result::Result<Vec<u8>, String> {
    let a = Array2::from_shape_vec((map.height, map.width), map.data.clone())
        .map_err(|e| e.to_string())?;
    let mut out = Vec::new();
    a.write_npy(&mut out).map_err(|e| e.to_string())?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.npy");
        let m = Map::from_values(3, 2, vec![1.0, f32::NAN, 3.0, 4.0, 5.0, 6.25]);
        std::fs::write(&p, encode_npy(&m).unwrap()).unwrap();
        let back = read_npy(&p).unwrap();
        assert_eq!(back.width, 3);
        assert_eq!(back.height, 2);
        assert_eq!(back.get(2, 1), 6.25);
        assert!(back.get(1, 0).is_nan());
    }

    #[test]
    fn f64_npy_is_read() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.npy");
        let a = Array2::<f64>::from_shape_vec((1, 2), vec![f64::INFINITY, 2.5]).unwrap();
        let mut bytes = Vec::new();
        a.write_npy(&mut bytes).unwrap();
        std::fs::write(&p, bytes).unwrap();
        let m = read_npy(&p).unwrap();
        assert!(m.get(0, 0).is_nan());
        assert_eq!(m.get(1, 0), 2.5);
    }

    #[test]
    fn a_header_claiming_more_than_the_file_holds_is_refused() {
        let header = "{'descr': '<f4', 'fortran_order': False, 'shape': (100000, 100000), }";
        let header = format!("{header:<117}\n");
        let mut b = b"\x93NUMPY\x01\x00".to_vec();
        b.extend_from_slice(&(header.len() as u16).to_le_bytes());
        b.extend_from_slice(header.as_bytes());
        b.extend_from_slice(&[0u8; 16]);
        let e = decode_npy(&b, Path::new("huge.npy"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("huge.npy") && e.contains("truncated"), "{e}");
    }

    #[test]
    fn garbage_is_a_format_error_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.npz");
        std::fs::write(&p, b"not a zip").unwrap();
        let e = read_npz(&p).unwrap_err().to_string();
        assert!(e.contains("bad.npz"), "{e}");
    }
}
