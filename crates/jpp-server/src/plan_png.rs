//! A top view of a plan, for people: the place table (light grey), the
//! scene clouds (grey), the object as seen (blue) and as placed (green),
//! the hand's spheres at the grasp and at the place (orange outlines) and
//! the palm's path (purple). +x to the right, +y up, 4 pixels per cm.

use std::path::Path;

use anyhow::Result;
use jpp_core::planner::{HandArm, Plan, Scene, SpherePoses};
use nalgebra::Point3;

const PX_PER_M: f64 = 400.0;

struct Canvas {
    w: usize,
    h: usize,
    min: [f64; 2],
    rgb: Vec<u8>,
}

impl Canvas {
    fn pixel(&self, x: f64, y: f64) -> Option<(usize, usize)> {
        let c = ((x - self.min[0]) * PX_PER_M).floor();
        let r = self.h as f64 - 1.0 - ((y - self.min[1]) * PX_PER_M).floor();
        (c >= 0.0 && r >= 0.0 && (c as usize) < self.w && (r as usize) < self.h).then_some((r as usize, c as usize))
    }
    fn put(&mut self, x: f64, y: f64, colour: [u8; 3]) {
        if let Some((r, c)) = self.pixel(x, y) {
            let i = (r * self.w + c) * 3;
            self.rgb[i..i + 3].copy_from_slice(&colour);
        }
    }
    fn dot(&mut self, p: &Point3<f64>, colour: [u8; 3]) {
        for dx in [-0.5, 0.5] {
            for dy in [-0.5, 0.5] {
                self.put(p.x + dx / PX_PER_M, p.y + dy / PX_PER_M, colour);
            }
        }
    }
    fn circle(&mut self, p: &Point3<f64>, r: f64, colour: [u8; 3]) {
        let n = ((r * PX_PER_M * 6.3).ceil() as usize).max(8);
        for k in 0..n {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            self.put(p.x + r * a.cos(), p.y + r * a.sin(), colour);
        }
    }
}

/// Writes the top view of `plan` in `scene` to `path`.
pub fn write(path: &Path, scene: &Scene, plan: &Plan, robot: &HandArm) -> Result<()> {
    let t = scene.table;
    let all = scene.object.iter().chain(&scene.place).chain(scene.grasp.iter().flatten());
    let (mut lo, mut hi) = ([t.min[0], t.min[1]], [t.max[0], t.max[1]]);
    for p in all {
        lo = [lo[0].min(p.x), lo[1].min(p.y)];
        hi = [hi[0].max(p.x), hi[1].max(p.y)];
    }
    let pad = 0.05;
    let (lo, hi) = ([lo[0] - pad, lo[1] - pad], [hi[0] + pad, hi[1] + pad]);
    let w = (((hi[0] - lo[0]) * PX_PER_M).ceil() as usize).clamp(16, 1600);
    let h = (((hi[1] - lo[1]) * PX_PER_M).ceil() as usize).clamp(16, 1600);
    let mut c = Canvas { w, h, min: lo, rgb: vec![255; w * h * 3] };
    // The table, pixel by pixel: each pixel whose centre is on it (a walk
    // over the table itself took as long as the table is large, and for
    // ever where a step below its coordinates' rounding did not move).
    for r in 0..h {
        for col in 0..w {
            let x = lo[0] + (col as f64 + 0.5) / PX_PER_M;
            let y = lo[1] + ((h - 1 - r) as f64 + 0.5) / PX_PER_M;
            if (t.min[0]..=t.max[0]).contains(&x) && (t.min[1]..=t.max[1]).contains(&y) {
                c.put(x, y, [228, 228, 228]);
            }
        }
    }
    for p in scene.place.iter().chain(scene.grasp.iter().flatten()).filter(|p| p.z > t.z + 0.01) {
        c.dot(p, [120, 120, 120]);
    }
    for p in &scene.object {
        c.dot(p, [40, 90, 220]);
    }
    if !plan.q_grasp.is_empty() && plan.status.name() != "error" {
        for seg in &plan.trajectory {
            for q in &seg.positions {
                if let Ok(x) = robot.palm(q) {
                    c.put(x.translation.x, x.translation.y, [150, 40, 170]);
                }
            }
        }
        for p in &scene.object {
            c.dot(&(plan.place_transform * p), [30, 160, 60]);
        }
        let mut sp = SpherePoses::default();
        for q in [&plan.q_grasp, &plan.q_place] {
            if robot.spheres(q, plan.preshape, &mut sp).is_ok() {
                for (i, p) in sp.centers.iter().enumerate() {
                    if robot.on_hand[i] {
                        c.circle(p, robot.radii()[i], [240, 140, 20]);
                    }
                }
            }
        }
    }
    crate::slice_png::write_rgb(path, w, h, &c.rgb)
}
