//! Point-cloud files in a format `jpp sdf` reads: binary little-endian
//! PLY with float x, y, z.

use std::io::Write;
use std::path::Path;

use nalgebra::Point3;

use crate::{Error, Result};

/// The PLY bytes of a cloud.
pub fn ply_bytes(points: &[Point3<f64>]) -> Vec<u8> {
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\ncomment jpp-sim partial-view cloud, metres, world frame\n\
         element vertex {}\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
        points.len()
    )
    .into_bytes();
    out.reserve(points.len() * 12);
    for p in points {
        for c in [p.x, p.y, p.z] {
            out.extend_from_slice(&(c as f32).to_le_bytes());
        }
    }
    out
}

/// Writes a cloud as binary PLY.
pub fn write_ply(path: &Path, points: &[Point3<f64>]) -> Result<()> {
    let mut f = std::fs::File::create(path).map_err(|e| Error::Io(format!("{}: {e}", path.display())))?;
    f.write_all(&ply_bytes(points)).map_err(|e| Error::Io(format!("{}: {e}", path.display())))
}
