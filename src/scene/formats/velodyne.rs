//! KITTI Velodyne scans: little-endian f32 quadruples (x, y, z, reflectance), velodyne frame.

use std::path::Path;

use crate::{Error, Result};

/// One LiDAR return in the velodyne frame (metres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VeloPoint {
    pub x: f32,
    pub y: f32,
    pub z: f32,
    pub reflectance: f32,
}

impl VeloPoint {
    /// Elevation angle above the sensor's horizontal plane, in degrees.
    pub fn elevation_deg(&self) -> f32 {
        self.z
            .atan2((self.x * self.x + self.y * self.y).sqrt())
            .to_degrees()
    }
}

pub fn read(path: &Path) -> Result<Vec<VeloPoint>> {
    let bytes = std::fs::read(path).map_err(|e| Error::read(path, e))?;
    decode(&bytes).map_err(|r| Error::format(path, r))
}

pub fn decode(bytes: &[u8]) -> Result<Vec<VeloPoint>, String> {
    if bytes.is_empty() {
        return Err("Velodyne scan is empty".into());
    }
    if !bytes.len().is_multiple_of(16) {
        return Err(format!(
            "Velodyne scan is truncated: {} bytes is not a multiple of 16 (4 × f32 per point)",
            bytes.len()
        ));
    }
    let f = |o: usize| f32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]);
    let pts: Vec<VeloPoint> = (0..bytes.len() / 16)
        .map(|i| {
            let o = i * 16;
            VeloPoint {
                x: f(o),
                y: f(o + 4),
                z: f(o + 8),
                reflectance: f(o + 12),
            }
        })
        .filter(|p| p.x.is_finite() && p.y.is_finite() && p.z.is_finite())
        .collect();
    Ok(pts)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decodes_and_rejects_truncation() {
        let mut b = Vec::new();
        for v in [1.0f32, 0.0, 1.0, 0.5] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        let p = decode(&b).unwrap();
        assert_eq!(p.len(), 1);
        assert!((p[0].elevation_deg() - 45.0).abs() < 1e-4);
        b.pop();
        assert!(decode(&b).unwrap_err().contains("truncated"));
    }
}
