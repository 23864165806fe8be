//! Helpers for jpp's end-to-end tests: cloud files written byte by byte,
//! independently of the readers under test.
#![allow(missing_docs, clippy::unwrap_used)]

use std::path::Path;

/// Writes `points` as a PLY file in `encoding` (`ascii`, `binary_little_endian`,
/// `binary_big_endian`) with `float` or `double` coordinates, plus an extra
/// per-vertex `uchar` property and a `face` element after the vertices, as
/// real files have.
pub fn write_ply(path: &Path, points: &[[f64; 3]], encoding: &str, scalar: &str) {
    let mut out = format!(
        "ply\nformat {encoding} 1.0\ncomment written by the jpp e2e tests\nelement vertex {}\n\
         property {scalar} x\nproperty {scalar} y\nproperty {scalar} z\nproperty uchar intensity\n\
         element face 0\nproperty list uchar int vertex_indices\nend_header\n",
        points.len()
    )
    .into_bytes();
    for p in points {
        match encoding {
            "ascii" => out.extend(format!("{} {} {} 7\n", p[0], p[1], p[2]).bytes()),
            _ => {
                let le = encoding == "binary_little_endian";
                for &v in p {
                    match (scalar, le) {
                        ("float", true) => out.extend((v as f32).to_le_bytes()),
                        ("float", false) => out.extend((v as f32).to_be_bytes()),
                        (_, true) => out.extend(v.to_le_bytes()),
                        (_, false) => out.extend(v.to_be_bytes()),
                    }
                }
                out.push(7);
            }
        }
    }
    std::fs::write(path, out).unwrap();
}

/// Writes an `(N, 3)` NPY file (format 1.0) with little-endian `f4` or `f8`
/// values, in C or Fortran order.
pub fn write_npy(path: &Path, points: &[[f64; 3]], f64_values: bool, fortran: bool) {
    let descr = if f64_values { "<f8" } else { "<f4" };
    let mut header = format!(
        "{{'descr': '{descr}', 'fortran_order': {}, 'shape': ({}, 3), }}",
        if fortran { "True" } else { "False" },
        points.len()
    );
    // Pad so that magic (6) + version (2) + length (2) + header is a multiple of 64, ending in '\n'.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend((header.len() as u16).to_le_bytes());
    out.extend(header.bytes());
    let values: Vec<f64> = if fortran {
        (0..3).flat_map(|a| points.iter().map(move |p| p[a])).collect()
    } else {
        points.iter().flatten().copied().collect()
    };
    for v in values {
        if f64_values {
            out.extend(v.to_le_bytes());
        } else {
            out.extend((v as f32).to_le_bytes());
        }
    }
    std::fs::write(path, out).unwrap();
}

/// Reads back a float32 NPY array and its shape.
pub fn read_npy_f32(path: &Path) -> (Vec<u64>, Vec<f32>) {
    let npy = npyz::NpyFile::new(std::fs::File::open(path).unwrap()).unwrap();
    let shape = npy.shape().to_vec();
    (shape, npy.into_vec().unwrap())
}
