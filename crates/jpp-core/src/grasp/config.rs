//! A grasp in the object frame: the palm's position, its approach axis
//! (palm +x) and its pinch axis (palm +z, from finger 3 towards fingers 1
//! and 2 on the bundled hand), and the preshape.
//! The two axes are the first and third columns of `R_OP`: a continuous
//! 6-D rotation representation (no wrap-around at π, unlike a rotation
//! vector or Euler angles), which networks learn and regress well.
//!
//! Vector layout ([`CONFIG_DIM`] = 10): `[p_x, p_y, p_z, a_x, a_y, a_z,
//! n_x, n_y, n_z, preshape]` with p the palm origin in O (metres), a the
//! approach axis and n the pinch axis in O (unit vectors), preshape in
//! radians.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::voxel::ObjectFrame;
use crate::{Error, Result};

/// Length of a grasp configuration vector.
pub const CONFIG_DIM: usize = 10;

/// A grasp in an object frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GraspConfig {
    /// `X_OP`: palm pose in the object frame.
    pub palm: Isometry3<f64>,
    /// Preshape (radians).
    pub preshape: f64,
}

impl GraspConfig {
    /// The grasp of a world palm pose `X_WP` in `frame`.
    pub fn from_world(frame: &ObjectFrame, palm_w: &Isometry3<f64>, preshape: f64) -> Self {
        Self { palm: frame.pose.inverse() * palm_w, preshape }
    }

    /// The palm pose in the world.
    pub fn palm_world(&self, frame: &ObjectFrame) -> Isometry3<f64> {
        frame.pose * self.palm
    }

    /// The configuration vector (see the module docs).
    pub fn to_vector(&self) -> [f64; CONFIG_DIM] {
        let r = self.palm.rotation.to_rotation_matrix();
        let (t, a, n) = (self.palm.translation.vector, r.matrix().column(0), r.matrix().column(2));
        [t.x, t.y, t.z, a.x, a.y, a.z, n.x, n.y, n.z, self.preshape]
    }

    /// The grasp of a configuration vector. The axes need not be unit or
    /// orthogonal (a network's or a sampler's output): the approach axis is
    /// normalised and the pinch axis made orthogonal to it (Gram–Schmidt).
    /// Degenerate axes are an error.
    pub fn from_vector(v: &[f64]) -> Result<Self> {
        if v.len() != CONFIG_DIM {
            return Err(Error::SizeMismatch { what: "grasp configuration".into(), expected: CONFIG_DIM, got: v.len() });
        }
        if v.iter().any(|x| !x.is_finite()) {
            return Err(Error::InvalidInput("grasp configuration has a non-finite value".into()));
        }
        let rotation = palm_rotation(&Vector3::new(v[3], v[4], v[5]), &Vector3::new(v[6], v[7], v[8]))?;
        Ok(Self {
            palm: Isometry3::from_parts(Translation3::from(Point3::new(v[0], v[1], v[2]).coords), rotation),
            preshape: v[9],
        })
    }
}

/// The palm orientation whose +x is `approach` and whose +z is `pinch`
/// made orthogonal to it (Gram–Schmidt; neither needs to be unit). An
/// approach axis shorter than 1e-9, or a pinch axis whose part across the
/// approach is shorter than 1e-9 of its length (parallel to it, or zero),
/// is an error.
pub fn palm_rotation(approach: &Vector3<f64>, pinch: &Vector3<f64>) -> Result<UnitQuaternion<f64>> {
    if approach.norm() < 1e-9 {
        return Err(Error::InvalidInput("grasp approach axis is zero".into()));
    }
    let x = approach.normalize();
    let z = pinch - x * x.dot(pinch);
    if z.norm() <= 1e-9 * pinch.norm() {
        return Err(Error::InvalidInput("grasp pinch axis is parallel to the approach axis".into()));
    }
    let z = z.normalize();
    let y = z.cross(&x);
    Ok(UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]))))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_short_pinch_axis_across_the_approach_is_a_pinch_and_a_parallel_or_zero_one_is_an_error() {
        let (x, y) = (Vector3::x(), Vector3::y());
        // Neither needs to be unit: 1e-10 long, across the approach.
        let r = palm_rotation(&(3.0 * x), &(1e-10 * y)).unwrap();
        assert!((r * Vector3::z() - y).norm() < 1e-12 && (r * Vector3::x() - x).norm() < 1e-12);
        for pinch in [x, 2.0 * x + 1e-12 * y, Vector3::zeros()] {
            let e = palm_rotation(&x, &pinch).unwrap_err();
            assert!(e.to_string().contains("parallel"), "{pinch:?}: {e}");
        }
        assert!(palm_rotation(&Vector3::zeros(), &y).unwrap_err().to_string().contains("zero"));
    }
}
