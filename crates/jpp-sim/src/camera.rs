//! A virtual depth camera: pinhole intrinsics, a pose, ray casting with
//! parry, Gaussian depth noise and dropout. Gives the depth image, the
//! segmented partial-view cloud of each object and the environment cloud.
//!
//! Camera frame (OpenCV): +z forward along the optical axis, +x right, +y
//! down. Depth is the z coordinate in that frame; 0 means no return.

use nalgebra::{Isometry3, Point3, Rotation3, UnitQuaternion, Vector3};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};
use rapier3d::math::Vector as RVec;
use rapier3d::parry::query::Ray;
use rapier3d::parry::shape::{Cuboid, SharedShape};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::pose::{Pose, to_rapier, to_rvec};
use crate::scene::Scene;
use crate::{Error, Result};

/// A pinhole depth camera.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Image width (pixels).
    pub width: usize,
    /// Image height (pixels).
    pub height: usize,
    /// Focal lengths and principal point (pixels).
    pub fx: f64,
    /// See `fx`.
    pub fy: f64,
    /// See `fx`.
    pub cx: f64,
    /// See `fx`.
    pub cy: f64,
    /// Pose of the camera frame in the world.
    pub pose: Pose,
    /// Standard deviation of the depth noise along each ray (metres).
    #[serde(default = "default_noise")]
    pub noise_std: f64,
    /// Probability that a pixel returns nothing.
    #[serde(default = "default_dropout")]
    pub dropout: f64,
    /// Largest range (metres).
    #[serde(default = "default_range")]
    pub max_range: f64,
}

fn default_noise() -> f64 {
    0.001
}
fn default_dropout() -> f64 {
    0.01
}
fn default_range() -> f64 {
    3.0
}

impl Camera {
    /// A camera at `eye` looking at `target` with image +y (down) as close
    /// to world −z as the view allows, a vertical field of view in
    /// degrees, and the default noise (1 mm) and dropout (1 %).
    pub fn looking_at(eye: [f64; 3], target: [f64; 3], width: usize, height: usize, vfov_deg: f64) -> Self {
        let (e, t) = (Vector3::from(eye), Vector3::from(target));
        let z = (t - e).normalize();
        let mut x = z.cross(&Vector3::z());
        if x.norm() < 1e-6 {
            x = Vector3::x(); // looking straight down or up
        }
        let x = x.normalize();
        let y = z.cross(&x);
        let r = Rotation3::from_basis_unchecked(&[x, y, z]);
        let f = height as f64 / 2.0 / (vfov_deg.to_radians() / 2.0).tan();
        Self {
            width,
            height,
            fx: f,
            fy: f,
            cx: width as f64 / 2.0,
            cy: height as f64 / 2.0,
            pose: Pose::from_iso(&Isometry3::from_parts(e.into(), UnitQuaternion::from_rotation_matrix(&r))),
            noise_std: default_noise(),
            dropout: default_dropout(),
            max_range: default_range(),
        }
    }

    /// Checks sizes and numbers.
    pub fn validate(&self) -> Result<()> {
        let ok = self.width > 0
            && self.height > 0
            && self.width.checked_mul(self.height).is_some_and(|n| n <= 4096 * 4096)
            && [self.fx, self.fy].iter().all(|f| f.is_finite() && *f > 0.0)
            && self.cx.is_finite()
            && self.cy.is_finite()
            && self.noise_std.is_finite()
            && self.noise_std >= 0.0
            && (0.0..=1.0).contains(&self.dropout)
            && self.max_range.is_finite()
            && self.max_range > 0.0;
        if !ok {
            return Err(Error::Invalid("camera: sizes, focal lengths, noise, dropout or range out of range".into()));
        }
        self.pose.validate("camera").map_err(Error::Invalid)
    }

    /// Unit direction of pixel (u, v)'s ray in the camera frame.
    pub fn ray_dir(&self, u: usize, v: usize) -> Vector3<f64> {
        Vector3::new((u as f64 + 0.5 - self.cx) / self.fx, (v as f64 + 0.5 - self.cy) / self.fy, 1.0).normalize()
    }
}

/// What a pixel saw.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Hit {
    /// Nothing within range, or a dropout.
    None,
    /// The scene's table with this index.
    Table(usize),
    /// The scene's object with this index.
    Object(usize),
}

/// A rendered frame.
#[derive(Clone, Debug)]
pub struct Render {
    /// The camera.
    pub camera: Camera,
    /// Depth per pixel, row major (metres; 0 = no return).
    pub depth: Vec<f32>,
    /// What each pixel saw.
    pub hits: Vec<Hit>,
    /// The measured (noisy) world point per pixel (NaN where no return).
    pub points: Vec<Point3<f64>>,
}

impl Render {
    /// World points of the pixels for which `keep` is true.
    pub fn cloud(&self, keep: impl Fn(Hit) -> bool) -> Vec<Point3<f64>> {
        self.hits.iter().zip(&self.points).filter(|(h, _)| **h != Hit::None && keep(**h)).map(|(_, p)| *p).collect()
    }

    /// The segmented partial-view cloud of object `i`.
    pub fn object_cloud(&self, i: usize) -> Vec<Point3<f64>> {
        self.cloud(|h| h == Hit::Object(i))
    }

    /// Everything the camera saw but object `except` (tables and the other
    /// objects): the environment cloud for the SDF.
    pub fn environment_cloud(&self, except: Option<usize>) -> Vec<Point3<f64>> {
        self.cloud(|h| except.is_none_or(|e| h != Hit::Object(e)))
    }

    /// An instance segmentation of [`environment_cloud`](Self::environment_cloud):
    /// the label of each of its points, in its order, 0 for a table and
    /// `1 + j` for object `j`.
    pub fn environment_labels(&self, except: Option<usize>) -> Vec<u32> {
        self.hits
            .iter()
            .filter(|&&h| h != Hit::None && except.is_none_or(|e| h != Hit::Object(e)))
            .map(|h| match h {
                Hit::Object(j) => 1 + *j as u32,
                _ => 0,
            })
            .collect()
    }

    /// Depth in millimetres, as a 16-bit grey PNG (0 = no return).
    pub fn depth_png(&self) -> Result<Vec<u8>> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.camera.width as u32, self.camera.height as u32);
            enc.set_color(png::ColorType::Grayscale);
            enc.set_depth(png::BitDepth::Sixteen);
            let mut w = enc.write_header().map_err(|e| Error::Io(e.to_string()))?;
            let data: Vec<u8> = self
                .depth
                .iter()
                .flat_map(|d| ((d * 1000.0).round().clamp(0.0, 65535.0) as u16).to_be_bytes())
                .collect();
            w.write_image_data(&data).map_err(|e| Error::Io(e.to_string()))?;
        }
        Ok(out)
    }
}

/// The scene's solids as parry shapes in world poses, tagged with what
/// they are. Tables are boxes; objects one shape per part.
pub fn scene_shapes(scene: &Scene) -> Vec<(Hit, SharedShape, Isometry3<f64>)> {
    let mut v = Vec::new();
    for (i, t) in scene.tables.iter().enumerate() {
        let h = t.half_extents();
        v.push((Hit::Table(i), SharedShape::new(Cuboid::new(to_rvec(&Vector3::from(h)))), t.box_pose()));
    }
    for (i, o) in scene.objects.iter().enumerate() {
        let x = o.pose.iso();
        for (s, p) in o.object.shapes() {
            v.push((Hit::Object(i), s, x * p));
        }
    }
    v
}

/// Renders the scene. Deterministic for a seed (each image row draws from
/// its own seeded generator, so the result does not depend on threads).
pub fn render(scene: &Scene, camera: &Camera, seed: u64) -> Result<Render> {
    camera.validate()?;
    scene.validate()?;
    let shapes: Vec<_> = scene_shapes(scene).into_iter().map(|(h, s, x)| (h, s, to_rapier(&x))).collect();
    let x_wc = camera.pose.iso();
    let origin = to_rvec(&x_wc.translation.vector);
    let noise = Normal::new(0.0, camera.noise_std).map_err(|e| Error::Invalid(e.to_string()))?;
    let rows: Vec<Vec<(f32, Hit, Point3<f64>)>> = (0..camera.height)
        .into_par_iter()
        .map(|v| {
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ (v as u64 + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15));
            (0..camera.width)
                .map(|u| {
                    let dc = camera.ray_dir(u, v);
                    let dw = x_wc.rotation * dc;
                    let ray = Ray::new(origin, to_rvec(&dw));
                    let mut best: Option<(f32, Hit)> = None;
                    for (hit, shape, pose) in &shapes {
                        let max = best.map_or(camera.max_range as f32, |b| b.0);
                        if let Some(t) = cast_ray(shape, pose, &ray, max) {
                            best = Some((t, *hit));
                        }
                    }
                    // Draw both numbers for every pixel so that the stream
                    // does not depend on what was hit.
                    let (drop, n): (f64, f64) = (rng.random(), noise.sample(&mut rng));
                    match best {
                        Some((t, hit)) if drop >= camera.dropout && t > 0.0 => {
                            let t = t as f64 + n;
                            let p = Point3::from(x_wc.translation.vector + dw * t);
                            ((t * dc.z) as f32, hit, p)
                        }
                        _ => (0.0, Hit::None, Point3::from([f64::NAN; 3])),
                    }
                })
                .collect()
        })
        .collect();
    let n = camera.width * camera.height;
    let (mut depth, mut hits, mut points) = (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
    for (d, h, p) in rows.into_iter().flatten() {
        depth.push(d);
        hits.push(h);
        points.push(p);
    }
    Ok(Render { camera: camera.clone(), depth, hits, points })
}

/// First hit of a ray with a solid shape. Cylinders are intersected in
/// closed form: parry casts rays on them by GJK, which is off by up to a
/// millimetre at the rims.
pub fn cast_ray(shape: &SharedShape, pose: &rapier3d::math::Pose, ray: &Ray, max: f32) -> Option<f32> {
    match shape.as_cylinder() {
        Some(c) => {
            let local = ray.inverse_transform_by(pose);
            ray_cylinder_y(local.origin, local.dir, c.radius, c.half_height).filter(|t| *t <= max)
        }
        None => shape.cast_ray(pose, ray, max, true),
    }
}

/// Smallest t ≥ 0 at which `o + t d` meets the solid cylinder of radius
/// `r` about the y axis, |y| ≤ `h` (0 if the origin is inside).
fn ray_cylinder_y(o: RVec, d: RVec, r: f32, h: f32) -> Option<f32> {
    let (o, d) = (o.as_dvec3(), d.as_dvec3());
    let (r, h) = (r as f64, h as f64);
    let inside =
        |p: rapier3d::glamx::DVec3| p.x * p.x + p.z * p.z <= r * r * (1.0 + 1e-12) && p.y.abs() <= h * (1.0 + 1e-12);
    if inside(o) {
        return Some(0.0);
    }
    let mut best = f64::INFINITY;
    // Side: (ox + t dx)² + (oz + t dz)² = r².
    let a = d.x * d.x + d.z * d.z;
    if a > 0.0 {
        let b = o.x * d.x + o.z * d.z;
        let c = o.x * o.x + o.z * o.z - r * r;
        let disc = b * b - a * c;
        if disc >= 0.0 {
            let t = (-b - disc.sqrt()) / a;
            if t >= 0.0 && (o.y + t * d.y).abs() <= h {
                best = best.min(t);
            }
        }
    }
    // Caps: y = ±h.
    if d.y != 0.0 {
        for y in [-h, h] {
            let t = (y - o.y) / d.y;
            let (x, z) = (o.x + t * d.x, o.z + t * d.z);
            if t >= 0.0 && x * x + z * z <= r * r {
                best = best.min(t);
            }
        }
    }
    best.is_finite().then_some(best as f32)
}

/// Distance from `p` to the nearest solid of the scene (0 inside one).
pub fn distance_to_scene(shapes: &[(Hit, SharedShape, Isometry3<f64>)], p: &Point3<f64>) -> (f64, Hit) {
    let q: RVec = to_rvec(&p.coords);
    shapes
        .iter()
        .map(|(h, s, x)| (s.distance_to_point(&to_rapier(x), q, true) as f64, *h))
        .fold((f64::INFINITY, Hit::None), |a, b| if b.0 < a.0 { b } else { a })
}
