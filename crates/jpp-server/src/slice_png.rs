//! A horizontal slice of a field as a PNG, for people.
//!
//! Colours: white at the zero level, deepening to red with distance outside
//! and to blue inside (saturated at the truncation); the zero level drawn in
//! black, and grey contours every 2 cm outside. +x to the right, +y up.

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use anyhow::{Context, Result};
use jpp_sdf::DistanceField;
use nalgebra::Point3;

/// Writes the slice of `field` at height `z` (metres) to `path`.
pub fn write(path: &Path, field: &DistanceField, z: f64) -> Result<()> {
    let grid = field.grid();
    let [nx, ny, _] = grid.dims();
    let scale = (640 / nx.max(ny)).clamp(1, 8);
    let (w, h) = (nx * scale, ny * scale);
    let vs = grid.voxel_size() / scale as f64;
    let min = grid.min();
    // Distances at pixel centres, row 0 at the top (largest y).
    let d: Vec<f64> = (0..h)
        .flat_map(|r| (0..w).map(move |c| (r, c)))
        .map(|(r, c)| {
            let p = Point3::new(min.x + (c as f64 + 0.5) * vs, min.y + ((h - 1 - r) as f64 + 0.5) * vs, z);
            field.sample(&p).distance
        })
        .collect();
    let t = field.truncation();
    let contour = |v: f64| (v / 0.02).floor() as i64;
    let mut rgb = Vec::with_capacity(w * h * 3);
    for r in 0..h {
        for c in 0..w {
            let v = d[r * w + c];
            let right = if c + 1 < w { d[r * w + c + 1] } else { v };
            let below = if r + 1 < h { d[(r + 1) * w + c] } else { v };
            let px = if (v < 0.0) != (right < 0.0) || (v < 0.0) != (below < 0.0) {
                [0, 0, 0]
            } else if v > 0.0 && (contour(v) != contour(right) || contour(v) != contour(below)) && v < t {
                [140, 140, 140]
            } else {
                let s = (v.abs() / t).min(1.0);
                let fade = (255.0 * (1.0 - 0.85 * s)) as u8;
                if v >= 0.0 { [255, fade, fade] } else { [fade, fade, 255] }
            };
            rgb.extend_from_slice(&px);
        }
    }
    write_rgb(path, w, h, &rgb)
}

/// Writes an 8-bit RGB image, rows top to bottom, as a PNG file.
pub(crate) fn write_rgb(path: &Path, w: usize, h: usize, rgb: &[u8]) -> Result<()> {
    let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut enc = png::Encoder::new(BufWriter::new(file), w as u32, h as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc.write_header().with_context(|| format!("cannot write {}", path.display()))?;
    writer.write_image_data(rgb).with_context(|| format!("cannot write {}", path.display()))?;
    writer.finish().with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}
