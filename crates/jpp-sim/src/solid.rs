//! Contact tests for the kinematic checks (the arm's links and the open
//! hand against the scene, the palm's depth in a table), in double
//! precision.
//!
//! rapier runs parry in single precision, and there parry's GJK misjudges
//! pairs of these primitives near touching. Measured on random poses within
//! 2 cm of touching (finger-, cup-, link- and table-sized cuboids,
//! cylinders, capsules and balls) against a brute-force reference (dense
//! points on each surface against the other's exact point projection):
//! `intersection_test` called pairs touching that were up to 7.7 mm apart
//! (a cuboid and a cylinder: about 4 in 1 000 such pairs), and `contact`
//! called overlapping pairs apart, some by more than its prediction
//! distance. The same queries in double precision (`parry3d-f64`, the same
//! code) agreed with the reference on every pair checked
//! (`crates/jpp-sim/tests/solid.rs`). The physics stays in rapier's single
//! precision; only these verdicts are taken in double.

use nalgebra::Isometry3;
use parry3d_f64::math::{Pose, Rotation, Vector};
use parry3d_f64::query;
use parry3d_f64::shape::{Ball, Capsule, Cuboid, Cylinder, Shape};
use rapier3d::parry::shape::{Shape as Shape32, TypedShape as Typed32};

use crate::{Error, Result};

/// A convex primitive in double precision, for [`touching`] and
/// [`signed_distance`].
#[derive(Clone, Debug)]
pub enum Solid {
    /// A box by its half extents.
    Cuboid(Cuboid),
    /// A cylinder along its y axis.
    Cylinder(Cylinder),
    /// A capsule between two points.
    Capsule(Capsule),
    /// A ball.
    Ball(Ball),
}

impl Solid {
    /// The double-precision copy of one of rapier's shapes: a cuboid, a
    /// cylinder, a capsule or a ball (what jpp-sim's objects, tables and
    /// the URDF's links are made of); anything else is an error.
    pub fn of(shape: &dyn Shape32) -> Result<Self> {
        let v = |p: rapier3d::math::Vector| Vector::new(p.x as f64, p.y as f64, p.z as f64);
        Ok(match shape.as_typed_shape() {
            Typed32::Cuboid(c) => Solid::Cuboid(Cuboid::new(v(c.half_extents))),
            Typed32::Cylinder(c) => Solid::Cylinder(Cylinder::new(c.half_height as f64, c.radius as f64)),
            Typed32::Capsule(c) => Solid::Capsule(Capsule::new(v(c.segment.a), v(c.segment.b), c.radius as f64)),
            Typed32::Ball(b) => Solid::Ball(Ball::new(b.radius as f64)),
            _ => {
                return Err(Error::Invalid(format!(
                    "a {:?} is not supported by jpp-sim's kinematic checks (cuboids, cylinders, capsules, balls)",
                    shape.shape_type()
                )));
            }
        })
    }

    fn shape(&self) -> &dyn Shape {
        match self {
            Solid::Cuboid(s) => s,
            Solid::Cylinder(s) => s,
            Solid::Capsule(s) => s,
            Solid::Ball(s) => s,
        }
    }
}

fn pose(x: &Isometry3<f64>) -> Pose {
    let t = x.translation.vector;
    let q = x.rotation.coords;
    Pose::from_parts(Vector::new(t.x, t.y, t.z), Rotation::from_xyzw(q.x, q.y, q.z, q.w))
}

/// Whether `a` at `xa` and `b` at `xb` touch or overlap.
pub fn touching(a: &Solid, xa: &Isometry3<f64>, b: &Solid, xb: &Isometry3<f64>) -> bool {
    query::intersection_test(&pose(xa), a.shape(), &pose(xb), b.shape()).is_ok_and(|i| i.intersecting)
}

/// The signed distance between `a` at `xa` and `b` at `xb` (m): the gap
/// between them, or, negative, how deep they overlap (the least distance
/// that separates them).
pub fn signed_distance(a: &Solid, xa: &Isometry3<f64>, b: &Solid, xb: &Isometry3<f64>) -> f64 {
    let (pa, pb) = (pose(xa), pose(xb));
    match query::contact(&pa, a.shape(), &pb, b.shape(), 0.0) {
        Ok(Some(c)) if c.dist <= 0.0 => c.dist,
        _ => query::distance(&pa, a.shape(), &pb, b.shape()).map_or(0.0, |d| d.distance),
    }
}

/// The distance between `a` at `xa` and `b` at `xb` (m; 0 where they
/// touch or overlap).
pub fn distance(a: &Solid, xa: &Isometry3<f64>, b: &Solid, xb: &Isometry3<f64>) -> f64 {
    signed_distance(a, xa, b, xb).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rapier3d::parry::shape::SharedShape;

    #[test]
    fn a_cuboid_4_mm_off_a_cylinders_rim_is_apart_in_double_precision() {
        // A finger link over a cup's rim, from a benchmark run (inline,
        // trial 0, planner seed 1) where single precision said touching.
        let cuboid = SharedShape::cuboid(0.008, 0.011, 0.0225);
        let cylinder = SharedShape::cylinder(0.089_472_43, 0.030_196_28);
        let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            -0.466_130_7,
            -0.473_324_78,
            0.473_207_92,
            -0.578_584_55,
        ));
        let x = Isometry3::from_parts(nalgebra::Translation3::new(-0.031_648_576, 0.115_341_544, 0.026_862_83), q);
        let (a, b) = (Solid::of(cuboid.as_ref()).unwrap(), Solid::of(cylinder.as_ref()).unwrap());
        let id = Isometry3::identity();
        assert!(!touching(&a, &x, &b, &id));
        // A brute-force reference put the gap at 3.74 mm.
        let d = signed_distance(&a, &x, &b, &id);
        assert!((d - 0.003_74).abs() < 2e-4, "{d}");
        // The same pair in single precision, as rapier's parry has it: the
        // reason for this module (if parry fixes it, this module can go).
        let single = rapier3d::parry::query::intersection_test(
            &crate::pose::to_rapier(&x),
            cuboid.as_ref(),
            &crate::pose::to_rapier(&id),
            cylinder.as_ref(),
        )
        .unwrap()
        .intersecting;
        assert!(single, "single-precision parry now gets this pair right");
    }

    #[test]
    fn shapes_outside_the_supported_primitives_are_refused() {
        let cone = SharedShape::cone(0.1, 0.05);
        let e = Solid::of(cone.as_ref()).unwrap_err();
        assert!(e.to_string().contains("Cone"), "{e}");
    }
}
