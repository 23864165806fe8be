//! A synthetic partial-view tabletop cloud, for examples, tests and benches.
//!
//! A table top and a few upright boxes and cylinders of YCB-like sizes,
//! seen by one pinhole depth camera: rays are cast analytically, depth gets
//! Gaussian noise along the ray and some pixels drop out. The physics-grade
//! scene generator (object library, stable poses, parry ray casting) is
//! `jpp-sim`'s; this one exists so that `jpp-sdf` can be exercised on a
//! realistic cloud without depending on it.

use nalgebra::{Point3, Vector3};

/// A generated scene: the cloud and what is needed to fill and grid it.
#[derive(Clone, Debug)]
pub struct TabletopCloud {
    /// Observed points, world frame (metres).
    pub points: Vec<Point3<f64>>,
    /// Camera origin (metres).
    pub camera: Point3<f64>,
    /// Height of the table top (metres).
    pub table_z: f64,
    /// Minimum corner of the workspace the scene lives in (metres).
    pub min: Point3<f64>,
    /// Maximum corner of that workspace (metres).
    pub max: Point3<f64>,
}

#[derive(Clone, Copy, Debug)]
enum Shape {
    /// Upright box: centre (x, y), half extents, yaw.
    Box { x: f64, y: f64, half: Vector3<f64>, yaw: f64 },
    /// Upright cylinder standing on the table.
    Cylinder { x: f64, y: f64, radius: f64, height: f64 },
}

/// YCB-like sizes (metres), DESIGN.md §5: boxes as full extents, cylinders as (diameter, height).
const BOXES: [[f64; 3]; 4] =
    [[0.060, 0.158, 0.210], [0.038, 0.089, 0.175], [0.057, 0.057, 0.057], [0.085, 0.085, 0.200]];
const CYLINDERS: [[f64; 2]; 3] = [[0.075, 0.250], [0.102, 0.139], [0.066, 0.101]];

/// A deterministic scene for `seed`: a 0.8 × 0.6 m table top at z = 0,
/// `objects` objects on it, a `width × height` camera looking down at it
/// from the robot's side. At 640 × 480 the cloud has about 200 k points.
pub fn tabletop(seed: u64, objects: usize, width: usize, height: usize) -> TabletopCloud {
    let mut rng = SplitMix64(seed ^ 0x9e37_79b9_7f4a_7c15);
    let (x_range, y_range) = ((0.0, 0.8), (-0.3, 0.3));
    let mut shapes: Vec<(Shape, f64)> = Vec::new();
    let mut tries = 0;
    while shapes.len() < objects && tries < 1000 {
        tries += 1;
        let x = rng.uniform(0.12, 0.68);
        let y = rng.uniform(-0.2, 0.2);
        let scale = rng.uniform(0.85, 1.15);
        let (shape, radius) = if rng.uniform(0.0, 1.0) < 0.6 {
            let s = BOXES[rng.below(BOXES.len())];
            let half = Vector3::new(s[0], s[1], s[2]) * (0.5 * scale);
            (Shape::Box { x, y, half, yaw: rng.uniform(-std::f64::consts::PI, std::f64::consts::PI) }, half.xy().norm())
        } else {
            let c = CYLINDERS[rng.below(CYLINDERS.len())];
            let radius = 0.5 * c[0] * scale;
            (Shape::Cylinder { x, y, radius, height: c[1] * scale }, radius)
        };
        let clear = shapes.iter().all(|(s, r)| {
            let (sx, sy) = match *s {
                Shape::Box { x, y, .. } | Shape::Cylinder { x, y, .. } => (x, y),
            };
            (sx - x).hypot(sy - y) > r + radius + 0.02
        });
        if clear {
            shapes.push((shape, radius));
        }
    }

    let camera = Point3::new(-0.2, 0.05, 0.8);
    let target = Point3::new(0.4, 0.0, 0.05);
    let forward = (target - camera).normalize();
    let right = forward.cross(&Vector3::z()).normalize();
    let down = forward.cross(&right);
    let focal = 0.5 * width as f64 / (22f64.to_radians()).tan(); // 44° horizontal field of view
    let (cx, cy) = (0.5 * width as f64, 0.5 * height as f64);
    let mut points = Vec::with_capacity(width * height);
    for v in 0..height {
        for u in 0..width {
            let dir = (forward * focal + right * (u as f64 + 0.5 - cx) + down * (v as f64 + 0.5 - cy)).normalize();
            let mut t_hit = f64::INFINITY;
            if dir.z < 0.0 {
                let t = -camera.z / dir.z;
                let p = camera + dir * t;
                if (x_range.0..x_range.1).contains(&p.x) && (y_range.0..y_range.1).contains(&p.y) {
                    t_hit = t;
                }
            }
            for (s, _) in &shapes {
                if let Some(t) = intersect(s, &camera, &dir) {
                    t_hit = t_hit.min(t);
                }
            }
            if !t_hit.is_finite() || rng.uniform(0.0, 1.0) < 0.02 {
                continue; // nothing there, or a dropped-out pixel
            }
            points.push(camera + dir * (t_hit + 0.001 * rng.normal()));
        }
    }
    TabletopCloud { points, camera, table_z: 0.0, min: Point3::new(0.0, -0.3, -0.05), max: Point3::new(0.8, 0.3, 0.35) }
}

/// Nearest positive ray parameter at which `o + t·d` meets the shape.
fn intersect(shape: &Shape, o: &Point3<f64>, d: &Vector3<f64>) -> Option<f64> {
    match *shape {
        Shape::Box { x, y, half, yaw } => {
            // Ray in the box frame (centre at half height on the table).
            let (s, c) = yaw.sin_cos();
            let rel = o - Point3::new(x, y, half.z);
            let ol = Vector3::new(c * rel.x + s * rel.y, -s * rel.x + c * rel.y, rel.z);
            let dl = Vector3::new(c * d.x + s * d.y, -s * d.x + c * d.y, d.z);
            let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
            for a in 0..3 {
                if dl[a].abs() < 1e-15 {
                    if ol[a].abs() > half[a] {
                        return None;
                    }
                } else {
                    let (ta, tb) = ((-half[a] - ol[a]) / dl[a], (half[a] - ol[a]) / dl[a]);
                    t0 = t0.max(ta.min(tb));
                    t1 = t1.min(ta.max(tb));
                }
            }
            (t0 <= t1 && t0 > 0.0).then_some(t0)
        }
        Shape::Cylinder { x, y, radius, height } => {
            let (px, py) = (o.x - x, o.y - y);
            let mut best = None::<f64>;
            // Side: |(p + t d)_xy| = r with 0 <= z <= height.
            let a = d.x * d.x + d.y * d.y;
            if a > 1e-15 {
                let b = 2.0 * (px * d.x + py * d.y);
                let c = px * px + py * py - radius * radius;
                let disc = b * b - 4.0 * a * c;
                if disc >= 0.0 {
                    let t = (-b - disc.sqrt()) / (2.0 * a);
                    let z = o.z + t * d.z;
                    if t > 0.0 && (0.0..=height).contains(&z) {
                        best = Some(t);
                    }
                }
            }
            // Top cap.
            if d.z.abs() > 1e-15 {
                let t = (height - o.z) / d.z;
                let (qx, qy) = (px + t * d.x, py + t * d.y);
                if t > 0.0 && qx * qx + qy * qy <= radius * radius {
                    best = Some(best.map_or(t, |b| b.min(t)));
                }
            }
            best
        }
    }
}

/// SplitMix64 (Steele, Lea & Flood 2014): small, seedable, good enough here.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `[lo, hi)`.
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }

    /// Standard normal (Box–Muller).
    fn normal(&mut self) -> f64 {
        let u1 = self.uniform(f64::MIN_POSITIVE, 1.0);
        let u2 = self.uniform(0.0, 1.0);
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scene_is_deterministic_and_lies_on_the_visible_surfaces() {
        let a = tabletop(7, 5, 160, 120);
        let b = tabletop(7, 5, 160, 120);
        assert_eq!(a.points, b.points);
        assert!(a.points.len() > 10_000, "{} points", a.points.len());
        // Everything is on or above the table (noise is 1 mm) and within the workspace.
        for p in &a.points {
            assert!(p.z > -0.006 && p.z < 0.3, "{p}");
            assert!(p.x > -0.006 && p.x < 0.806 && p.y.abs() < 0.306, "{p}");
        }
        // Some points are on objects, not all on the table.
        let raised = a.points.iter().filter(|p| p.z > 0.02).count();
        assert!(raised > a.points.len() / 20, "{raised} raised points");
        assert_ne!(tabletop(8, 5, 160, 120).points, a.points);
    }
}
