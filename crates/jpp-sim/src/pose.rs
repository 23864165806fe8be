//! Poses in files and at the rapier boundary.
//!
//! jpp works in `f64` nalgebra types; rapier 0.36 and parry 0.31 use `f32`
//! glam types. The conversion happens here and nowhere else.

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d::math::{Pose as RPose, Rotation as RRot, Vector as RVec};
use serde::{Deserialize, Serialize};

/// A rigid pose as it appears in JSON files: position in metres and a unit
/// quaternion in ROS order `[x, y, z, w]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position (metres).
    pub position: [f64; 3],
    /// Orientation quaternion `[x, y, z, w]` (normalised on use).
    #[serde(default = "identity_quat")]
    pub orientation: [f64; 4],
}

fn identity_quat() -> [f64; 4] {
    [0.0, 0.0, 0.0, 1.0]
}

impl Default for Pose {
    fn default() -> Self {
        Self { position: [0.0; 3], orientation: identity_quat() }
    }
}

impl Pose {
    /// The pose as an isometry. The quaternion is normalised; a zero or
    /// non-finite one is rejected by [`Pose::validate`], not here.
    pub fn iso(&self) -> Isometry3<f64> {
        let [x, y, z, w] = self.orientation;
        let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        Isometry3::from_parts(Translation3::from(Vector3::from(self.position)), q)
    }

    /// The pose of an isometry.
    pub fn from_iso(x: &Isometry3<f64>) -> Self {
        let q = x.rotation.coords; // [i, j, k, w]
        Self { position: x.translation.vector.into(), orientation: [q.x, q.y, q.z, q.w] }
    }

    /// A translation only.
    pub fn at(x: f64, y: f64, z: f64) -> Self {
        Self { position: [x, y, z], ..Self::default() }
    }

    /// Checks that every number is finite, the position within
    /// [`MAX_COORDINATE`] of the origin, the quaternion not zero and its
    /// components within ±[`MAX_COORDINATE`] (rapier takes them as f32, and
    /// a larger quaternion's norm overflows).
    pub fn validate(&self, what: &str) -> Result<(), String> {
        if self.position.iter().chain(&self.orientation).any(|v| !v.is_finite()) {
            return Err(format!("{what}: pose has a non-finite number"));
        }
        if self.position.iter().chain(&self.orientation).any(|v| v.abs() > MAX_COORDINATE) {
            return Err(format!(
                "{what}: pose has a number beyond ±{MAX_COORDINATE} (metres, or quaternion components)"
            ));
        }
        let n: f64 = self.orientation.iter().map(|v| v * v).sum::<f64>().sqrt();
        if n < 1e-9 {
            return Err(format!("{what}: orientation quaternion is zero"));
        }
        Ok(())
    }
}

/// The largest position coordinate (metres) or quaternion component of a
/// [`Pose`]: a tabletop scene in kilometres is a unit error.
pub const MAX_COORDINATE: f64 = 1e3;

/// nalgebra → rapier pose.
pub fn to_rapier(x: &Isometry3<f64>) -> RPose {
    let t = x.translation.vector;
    let q = x.rotation.coords;
    RPose::from_parts(
        RVec::new(t.x as f32, t.y as f32, t.z as f32),
        RRot::from_xyzw(q.x as f32, q.y as f32, q.z as f32, q.w as f32).normalize(),
    )
}

/// rapier → nalgebra pose.
pub fn from_rapier(p: &RPose) -> Isometry3<f64> {
    let t = p.translation;
    let q = p.rotation;
    Isometry3::from_parts(
        Translation3::new(t.x as f64, t.y as f64, t.z as f64),
        UnitQuaternion::from_quaternion(Quaternion::new(q.w as f64, q.x as f64, q.y as f64, q.z as f64)),
    )
}

/// nalgebra point or vector → rapier vector.
pub fn to_rvec(v: &Vector3<f64>) -> RVec {
    RVec::new(v.x as f32, v.y as f32, v.z as f32)
}

/// rapier vector → nalgebra point.
pub fn to_point(v: RVec) -> Point3<f64> {
    Point3::new(v.x as f64, v.y as f64, v.z as f64)
}

/// Angle (radians) between the z axes of two rotations: how far a body
/// has tipped relative to a reference orientation.
pub fn tilt(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    let za = a * Vector3::z();
    let zb = b * Vector3::z();
    za.dot(&zb).clamp(-1.0, 1.0).acos()
}
