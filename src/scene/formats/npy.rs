//! NumPy `.npy` / `.npz` maps (f32 or f64, 2-D; non-finite = invalid), through `ndarray-npy`.

use std::fs::File;
use std::path::Path;

use ndarray::Array2;
use ndarray_npy::{NpzReader, ReadNpyExt, WriteNpyExt};

use crate::{Error, Map, Result};

fn from_array(a: Array2<f32>) -> Map {
    let (h, w) = a.dim();
    Map::from_values(w, h, a.iter().copied().collect())
}

/// Reads a 2-D f32 or f64 `.npy`.
pub fn read_npy(path: &Path) -> Result<Map> {
    let bytes = std::fs::read(path).map_err(|e| Error::read(path, e))?;
    if let Ok(a) = Array2::<f32>::read_npy(std::io::Cursor::new(&bytes)) {
        return Ok(from_array(a));
    }
    match Array2::<f64>::read_npy(std::io::Cursor::new(&bytes)) {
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

/// Reads the first array of an `.npz` from any seekable reader; `path` names it in errors.
pub fn decode_npz<R: std::io::Read + std::io::Seek>(reader: R, path: &Path) -> Result<Map> {
    let mut npz = NpzReader::new(reader)
        .map_err(|e| Error::format(path, format!("not an .npz archive: {e}")))?;
    let mut names = npz
        .names()
        .map_err(|e| Error::format(path, format!("cannot list .npz arrays: {e}")))?;
    names.sort();
    let name = names
        .first()
        .cloned()
        .ok_or_else(|| Error::format(path, ".npz archive holds no array"))?;
    if let Ok(a) = npz.by_name::<ndarray::OwnedRepr<f32>, ndarray::Ix2>(&name) {
        return Ok(from_array(a));
    }
    match npz.by_name::<ndarray::OwnedRepr<f64>, ndarray::Ix2>(&name) {
        Ok(a) => Ok(from_array(a.mapv(|v| v as f32))),
        Err(e) => Err(Error::format(
            path,
            format!("array '{name}' is not a 2-D f32/f64 array: {e}"),
        )),
    }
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
    fn garbage_is_a_format_error_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.npz");
        std::fs::write(&p, b"not a zip").unwrap();
        let e = read_npz(&p).unwrap_err().to_string();
        assert!(e.contains("bad.npz"), "{e}");
    }
}
