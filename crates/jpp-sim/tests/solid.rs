//! The kinematic checks' contact tests (`jpp_sim::solid`) against a
//! brute-force reference, on the shapes they meet: the hand's finger links and
//! palm, the arm's link cylinders and wrist ball, objects' cylinders,
//! boxes and capsules, at random poses near touching.
#![allow(clippy::unwrap_used)]

use jpp_sim::solid::{Solid, distance, signed_distance, touching};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::math::Vector;
use parry3d_f64::query::PointQuery;
use parry3d_f64::shape::{Ball, Capsule, Cuboid, Cylinder};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rapier3d::parry::shape::SharedShape;

/// The reference shape: the same primitive, queried only by exact point
/// projection (no GJK).
enum Exact {
    Cuboid(Cuboid),
    Cylinder(Cylinder),
    Capsule(Capsule),
    Ball(Ball),
}

impl Exact {
    fn of(s: &SharedShape) -> Self {
        let v = |p: rapier3d::math::Vector| Vector::new(p.x as f64, p.y as f64, p.z as f64);
        if let Some(c) = s.as_cuboid() {
            Exact::Cuboid(Cuboid::new(v(c.half_extents)))
        } else if let Some(c) = s.as_cylinder() {
            Exact::Cylinder(Cylinder::new(c.half_height as f64, c.radius as f64))
        } else if let Some(c) = s.as_capsule() {
            Exact::Capsule(Capsule::new(v(c.segment.a), v(c.segment.b), c.radius as f64))
        } else {
            Exact::Ball(Ball::new(s.as_ball().unwrap().radius as f64))
        }
    }

    fn query(&self) -> &dyn PointQuery {
        match self {
            Exact::Cuboid(s) => s,
            Exact::Cylinder(s) => s,
            Exact::Capsule(s) => s,
            Exact::Ball(s) => s,
        }
    }

    /// Half the side of a box around the shape.
    fn reach(&self) -> f64 {
        match self {
            Exact::Cuboid(c) => c.half_extents.length(),
            Exact::Cylinder(c) => c.half_height.hypot(c.radius),
            Exact::Capsule(c) => c.half_height() + c.radius,
            Exact::Ball(b) => b.radius,
        }
    }

    /// Points on the surface, in the shape's frame, no two neighbours much
    /// more than `spacing` apart: random points of a box around the shape
    /// projected onto its surface.
    fn surface(&self, spacing: f64, rng: &mut Xoshiro256PlusPlus) -> Vec<Point3<f64>> {
        let r = self.reach();
        // Enough for the surface of the box around the shape at that spacing, twice over.
        let n = (2.0 * 24.0 * r * r / (spacing * spacing)) as usize;
        (0..n)
            .map(|_| {
                let p = Vector::new(rng.random_range(-r..r), rng.random_range(-r..r), rng.random_range(-r..r));
                let s = self.query().project_local_point(p, false).point;
                Point3::new(s.x, s.y, s.z)
            })
            .collect()
    }

    /// Signed-free distance from a world point to the shape at `x` (0 inside).
    fn distance_to(&self, x: &Isometry3<f64>, p: &Point3<f64>) -> f64 {
        let l = x.inverse() * p;
        self.query().distance_to_local_point(Vector::new(l.x, l.y, l.z), true)
    }
}

/// The reference: the least distance from a surface point of either shape
/// to the other (0 where one is inside the other).
fn brute(a: &Exact, xa: &Isometry3<f64>, b: &Exact, xb: &Isometry3<f64>, rng: &mut Xoshiro256PlusPlus) -> f64 {
    let mut best = f64::INFINITY;
    for (s, xs, o, xo) in [(a, xa, b, xb), (b, xb, a, xa)] {
        for p in s.surface(0.001, rng) {
            best = best.min(o.distance_to(xo, &(xs * p)));
            if best == 0.0 {
                return 0.0;
            }
        }
    }
    best
}

#[test]
fn touching_and_the_signed_distance_agree_with_brute_force_near_contact() {
    let shapes = [
        ("finger link", SharedShape::cuboid(0.008, 0.011, 0.0225)),
        ("palm", SharedShape::cylinder(0.0375, 0.062)),
        ("arm link", SharedShape::cylinder(0.1, 0.07)),
        ("wrist", SharedShape::ball(0.07)),
        ("cup", SharedShape::cylinder(0.0895, 0.0302)),
        ("box", SharedShape::cuboid(0.04, 0.06, 0.09)),
        ("capsule", SharedShape::capsule_z(0.05, 0.03)),
    ];
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2026);
    let (mut apart, mut overlapping) = (0, 0);
    for (na, a) in &shapes {
        for (nb, b) in &shapes {
            let (sa, sb) = (Solid::of(a.as_ref()).unwrap(), Solid::of(b.as_ref()).unwrap());
            let (ea, eb) = (Exact::of(a), Exact::of(b));
            let mut checked = 0;
            while checked < 6 {
                let mut v = || {
                    Vector3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0))
                };
                let xb = Isometry3::from_parts(
                    Translation3::from(Vector3::new(0.6, -0.3, 0.8) + v() * 0.1),
                    UnitQuaternion::from_scaled_axis(v() * 3.0),
                );
                let reach = ea.reach() + eb.reach();
                let xa = xb
                    * Isometry3::from_parts(
                        Translation3::from(v() * reach),
                        UnitQuaternion::from_scaled_axis(v() * 3.0),
                    );
                let d = distance(&sa, &xa, &sb, &xb);
                if d > 0.01 {
                    continue;
                }
                let truth = brute(&ea, &xa, &eb, &xb, &mut rng);
                // Within the reference's own resolution of touching: no verdict.
                if truth > 0.0 && truth < 0.001 {
                    continue;
                }
                checked += 1;
                let what = format!("{na} at {xa:?} against {nb} at {xb:?}: brute force {truth:.9} m");
                assert_eq!(touching(&sa, &xa, &sb, &xb), truth == 0.0, "touching: {what}");
                let sd = signed_distance(&sa, &xa, &sb, &xb);
                assert_eq!(sd <= 0.0, truth == 0.0, "signed distance {sd:.9}: {what}");
                if truth > 0.0 {
                    apart += 1;
                    // Surface points 1 mm apart find the gap to within about that.
                    // The reference is a distance between two real points, so the
                    // gap is no larger; GJK's answer may be, by micrometres.
                    assert!(d <= truth + 1e-4 && d > truth - 0.0015, "distance {d:.9}: {what}");
                } else {
                    overlapping += 1;
                    assert_eq!(d, 0.0, "{what}");
                }
            }
        }
    }
    // Both verdicts were put to the test.
    assert!(apart > 40 && overlapping > 40, "{apart} apart, {overlapping} overlapping");
}
