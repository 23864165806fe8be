//! The object library: primitive and compound rigid objects with mass and
//! friction, YCB-like named objects and seeded procedural variants, and a
//! fixed split into training and held-out test objects.
//!
//! Object frame: the origin is at the centre of the face the object rests
//! on, +z up, so an object at identity orientation whose pose has
//! `z = table top` rests on the table in its stable, upright pose.
//! Cylinders and capsules run along their part's local z (as in URDF).

use std::f64::consts::FRAC_PI_2;

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rapier3d::parry::shape::SharedShape;
use serde::{Deserialize, Serialize};

use crate::pose::{Pose, to_rapier};

/// A parry shape and its pose (in whatever frame the context says).
pub type PosedShape = (SharedShape, Isometry3<f64>);

/// A primitive solid, centred on its part frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Primitive {
    /// A box with these full side lengths (metres).
    Box {
        /// Side lengths along x, y, z.
        size: [f64; 3],
    },
    /// A cylinder along z.
    Cylinder {
        /// Radius (metres).
        radius: f64,
        /// Length along z (metres).
        length: f64,
    },
    /// A sphere.
    Sphere {
        /// Radius (metres).
        radius: f64,
    },
    /// A capsule along z: a cylinder of `length` with hemispherical caps.
    Capsule {
        /// Radius (metres).
        radius: f64,
        /// Length of the cylindrical part (metres).
        length: f64,
    },
}

impl Primitive {
    /// Volume (m³).
    pub fn volume(&self) -> f64 {
        use std::f64::consts::PI;
        match *self {
            Primitive::Box { size } => size[0] * size[1] * size[2],
            Primitive::Cylinder { radius, length } => PI * radius * radius * length,
            Primitive::Sphere { radius } => 4.0 / 3.0 * PI * radius.powi(3),
            Primitive::Capsule { radius, length } => PI * radius * radius * (length + 4.0 / 3.0 * radius),
        }
    }

    /// The parry shape, in the part frame (parry's cylinders and capsules
    /// run along y; the rotation to z is applied here).
    pub fn shared_shape(&self) -> (SharedShape, Isometry3<f64>) {
        let to_z = Isometry3::rotation(Vector3::x() * FRAC_PI_2); // y → z
        match *self {
            Primitive::Box { size } => (
                SharedShape::cuboid(size[0] as f32 / 2.0, size[1] as f32 / 2.0, size[2] as f32 / 2.0),
                Isometry3::identity(),
            ),
            Primitive::Cylinder { radius, length } => (SharedShape::cylinder(length as f32 / 2.0, radius as f32), to_z),
            Primitive::Sphere { radius } => (SharedShape::ball(radius as f32), Isometry3::identity()),
            Primitive::Capsule { radius, length } => (SharedShape::capsule_y(length as f32 / 2.0, radius as f32), to_z),
        }
    }

    /// The shapes rapier simulates the part with, in the part frame: the
    /// [`shared_shape`](Self::shared_shape), except for a cylinder that
    /// the object stands on, `base` being the sign (±1) of the part-frame
    /// z of the end it stands on. parry makes a cylinder's cap contacts
    /// from a square turned to face the contact; as a standing cylinder
    /// rocks, the square turns with it and feeds the rocking, so a bottle
    /// let go 10° off upright (its tipping angle is 23°) rocks harder
    /// until it falls over. Such a cylinder here is the cylinder shortened
    /// by [`CAP_INSET`] at its base, which keeps the sides, the top and
    /// the rim, plus [`CAP_SQUARES`] thin squares inscribed in the base
    /// and turned evenly: fixed polygons that it stands on, as a box does,
    /// so rocking dies out as on a real table. The squares are massless
    /// and touch the tables only (two cans' squares would hold them
    /// overlapping; the hand does not reach the bottom 4 mm). The camera
    /// still sees the true cylinder.
    pub fn sim_shapes(&self, base: Option<f64>) -> Vec<SimShape> {
        let (Primitive::Cylinder { radius, length }, Some(side)) = (*self, base) else {
            let (shape, pose) = self.shared_shape();
            return vec![SimShape { shape, pose, volume: self.volume(), tables_only: false }];
        };
        let side = side.signum();
        let e = CAP_INSET.min(length / 8.0);
        // The body runs from the top end to `e` short of the base.
        let (body, along_z) = Primitive::Cylinder { radius, length: length - e }.shared_shape();
        let pose = Isometry3::translation(0.0, 0.0, -side * e / 2.0) * along_z;
        let mut v = vec![SimShape { shape: body, pose, volume: self.volume(), tables_only: false }];
        let half = (radius * std::f64::consts::FRAC_1_SQRT_2) as f32;
        for k in 0..CAP_SQUARES {
            let turn = FRAC_PI_2 * k as f64 / CAP_SQUARES as f64;
            // From the base up to `e` into the body.
            let pose =
                Isometry3::translation(0.0, 0.0, side * (length / 2.0 - e)) * Isometry3::rotation(Vector3::z() * turn);
            v.push(SimShape { shape: SharedShape::cuboid(half, half, e as f32), pose, volume: 0.0, tables_only: true });
        }
        v
    }

    fn check(&self) -> Result<(), String> {
        let dims: Vec<f64> = match *self {
            Primitive::Box { size } => size.to_vec(),
            Primitive::Cylinder { radius, length } | Primitive::Capsule { radius, length } => vec![radius, length],
            Primitive::Sphere { radius } => vec![radius],
        };
        // A capsule's cylindrical part may be empty; every other size must be positive.
        let capsule = matches!(self, Primitive::Capsule { .. });
        for (i, d) in dims.iter().enumerate() {
            let min_ok = if capsule && i == 1 { *d >= 0.0 } else { *d > 0.0 };
            if !d.is_finite() || !min_ok || *d > 2.0 {
                return Err(format!("primitive size {d} is not a positive length up to 2 m"));
            }
        }
        Ok(())
    }
}

/// How far a simulated standing cylinder's own base sits inside it, where
/// the cap squares take over ([`Primitive::sim_shapes`]; m). Tilted less
/// than atan(inset / (r (1 − cos(π / 8)))) from upright, a cylinder of
/// radius r stands on the squares, further on its rim: 37° for the
/// 7 cm pitcher, 46° for the coffee can, more for narrower ones, each
/// past its tipping angle.
pub const CAP_INSET: f64 = 0.004;

/// Squares in a simulated standing cylinder's base: 2 make its footprint
/// a regular octagon inscribed in the base, within 8 % of the radius.
pub const CAP_SQUARES: usize = 2;

/// A shape rapier simulates an object part with
/// ([`Primitive::sim_shapes`]).
#[derive(Clone)]
pub struct SimShape {
    /// The shape.
    pub shape: SharedShape,
    /// Its pose in the part's (or, from [`ObjectSpec::sim_shapes`], the
    /// object's) frame.
    pub pose: Isometry3<f64>,
    /// The volume the object's mass is shared out by (m³; 0: massless).
    pub volume: f64,
    /// Collides with the tables only.
    pub tables_only: bool,
}

/// One solid part of an object, posed in the object frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Part {
    /// Pose of the part in the object frame.
    pub pose: Pose,
    /// The solid.
    pub shape: Primitive,
}

/// A rigid object: parts, mass, friction.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectSpec {
    /// Unique name; it decides the train/test split.
    pub name: String,
    /// Solid parts (at least one).
    pub parts: Vec<Part>,
    /// Total mass (kg), spread over the parts by volume.
    pub mass: f64,
    /// Coulomb friction coefficient.
    pub friction: f64,
}

/// Which half of the library an object belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    /// Objects the grasp network may be trained on.
    Train,
    /// Held-out objects, for evaluation only.
    Test,
}

impl Split {
    /// The split of an object name: a fixed hash, so that adding objects
    /// never moves an existing one across the split (about 1 in 5 is test).
    pub fn of(name: &str) -> Split {
        // FNV-1a, 64 bit.
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in name.bytes() {
            h ^= b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
        if h.is_multiple_of(5) { Split::Test } else { Split::Train }
    }
}

impl ObjectSpec {
    /// A single-part object whose part is centred `lift` above the origin.
    fn single(name: &str, shape: Primitive, lift: f64, mass: f64, friction: f64) -> Self {
        Self { name: name.into(), parts: vec![Part { pose: Pose::at(0.0, 0.0, lift), shape }], mass, friction }
    }

    /// An upright box resting on its `size[2]` face.
    pub fn cuboid(name: &str, size: [f64; 3], mass: f64, friction: f64) -> Self {
        Self::single(name, Primitive::Box { size }, size[2] / 2.0, mass, friction)
    }

    /// An upright cylinder.
    pub fn cylinder(name: &str, radius: f64, length: f64, mass: f64, friction: f64) -> Self {
        Self::single(name, Primitive::Cylinder { radius, length }, length / 2.0, mass, friction)
    }

    /// Checks sizes, mass and friction.
    pub fn validate(&self) -> Result<(), String> {
        let err = |m: String| format!("object {:?}: {m}", self.name);
        if self.parts.is_empty() {
            return Err(err("has no parts".into()));
        }
        for p in &self.parts {
            p.shape.check().map_err(err)?;
            p.pose.validate("part").map_err(err)?;
        }
        if !(self.mass.is_finite() && self.mass > 0.0) {
            return Err(err(format!("mass {} is not positive", self.mass)));
        }
        if !(self.friction.is_finite() && self.friction >= 0.0) {
            return Err(err(format!("friction {} is negative or not finite", self.friction)));
        }
        Ok(())
    }

    /// The split this object belongs to.
    pub fn split(&self) -> Split {
        Split::of(&self.name)
    }

    /// Parts as parry shapes posed in the object frame.
    pub fn shapes(&self) -> Vec<PosedShape> {
        self.parts
            .iter()
            .map(|p| {
                let (s, local) = p.shape.shared_shape();
                (s, p.pose.iso() * local)
            })
            .collect()
    }

    /// Parts as the shapes rapier simulates ([`Primitive::sim_shapes`]),
    /// posed in the object frame. A cylinder part stands the object on
    /// the table when its axis is vertical and one of its ends lies in the
    /// object's base plane (z = 0).
    pub fn sim_shapes(&self) -> Vec<SimShape> {
        self.parts
            .iter()
            .flat_map(|p| {
                let part = p.pose.iso();
                let base = match p.shape {
                    Primitive::Cylinder { length, .. } => {
                        let axis = part.rotation * Vector3::z();
                        let low_end = part.translation.z - axis.z.abs() * length / 2.0;
                        (axis.z.abs() > 0.999 && low_end.abs() < 1e-4).then(|| -axis.z.signum())
                    }
                    _ => None,
                };
                p.shape.sim_shapes(base).into_iter().map(move |s| SimShape { pose: part * s.pose, ..s })
            })
            .collect()
    }

    /// Total volume (m³), ignoring overlaps between parts.
    pub fn volume(&self) -> f64 {
        self.parts.iter().map(|p| p.shape.volume()).sum()
    }

    /// Centre of mass in the object frame: the parts' centres weighted by
    /// their volumes, as the simulator spreads the mass (overlaps ignored,
    /// as in [`volume`](Self::volume)).
    pub fn centre_of_mass(&self) -> Point3<f64> {
        let mut sum = Vector3::zeros();
        let mut total = 0.0;
        for p in &self.parts {
            let v = p.shape.volume();
            sum += v * p.pose.iso().translation.vector;
            total += v;
        }
        if total > 0.0 { Point3::from(sum / total) } else { Point3::origin() }
    }

    /// Axis-aligned bounds `(min, max)` of the object in its own frame.
    pub fn local_aabb(&self) -> (Point3<f64>, Point3<f64>) {
        let mut lo = Point3::from([f64::INFINITY; 3]);
        let mut hi = Point3::from([f64::NEG_INFINITY; 3]);
        for (shape, pose) in self.shapes() {
            let a = shape.compute_aabb(&to_rapier(&pose));
            for k in 0..3 {
                lo[k] = lo[k].min(a.mins[k] as f64);
                hi[k] = hi[k].max(a.maxs[k] as f64);
            }
        }
        (lo, hi)
    }

    /// Radius of the object's footprint about its z axis (for placing it
    /// away from table edges).
    pub fn footprint_radius(&self) -> f64 {
        let (lo, hi) = self.local_aabb();
        let x = lo.x.abs().max(hi.x.abs());
        let y = lo.y.abs().max(hi.y.abs());
        (x * x + y * y).sqrt()
    }

    /// Height of the object standing upright.
    pub fn height(&self) -> f64 {
        self.local_aabb().1.z
    }

    /// How far orientation `a` is tipped from `b` (radians), for this
    /// object: the angle between their z axes; for a lying capsule or
    /// cylinder (one part, axis horizontal), which may roll about its axis
    /// without tipping, the change of the axis's elevation instead; 0 for a
    /// sphere.
    pub fn tilt(&self, a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
        if self.is_rotation_invariant() {
            return 0.0;
        }
        if let [part] = self.parts.as_slice()
            && matches!(part.shape, Primitive::Capsule { .. } | Primitive::Cylinder { .. })
        {
            let axis = part.pose.iso().rotation * Vector3::z();
            if axis.z.abs() < 1e-6 {
                let elevation = |q: &UnitQuaternion<f64>| (q * axis).z.clamp(-1.0, 1.0).asin().abs();
                return (elevation(a) - elevation(b)).abs();
            }
        }
        crate::pose::tilt(a, b)
    }

    /// True if tipping the object over changes nothing (a single sphere), so
    /// that the upright test does not apply to it.
    pub fn is_rotation_invariant(&self) -> bool {
        self.parts.len() == 1 && matches!(self.parts[0].shape, Primitive::Sphere { .. })
    }
}

/// The YCB-like objects with the sizes of DESIGN.md §5 and a few
/// compounds (bottle, mug, L-shape), plus a ball and a capsule.
pub fn ycb_like() -> Vec<ObjectSpec> {
    let mut v = vec![
        ObjectSpec::cuboid("cracker_box", [0.060, 0.158, 0.210], 0.41, 0.8),
        ObjectSpec::cuboid("sugar_box", [0.038, 0.089, 0.175], 0.51, 0.8),
        mustard_bottle(),
        ObjectSpec::cylinder("chips_can", 0.0375, 0.250, 0.205, 0.7),
        ObjectSpec::cylinder("coffee_can", 0.051, 0.139, 0.414, 0.7),
        ObjectSpec::cylinder("soup_can", 0.033, 0.101, 0.349, 0.7),
        pitcher(),
        ObjectSpec::cuboid("rubiks_cube", [0.057, 0.057, 0.057], 0.094, 0.9),
        ObjectSpec::cuboid("wood_block", [0.085, 0.085, 0.200], 0.729, 0.8),
    ];
    v.push(bottle("bottle", 0.035, 0.16, 0.013, 0.05, 0.4, 0.7));
    v.push(mug("mug", 0.04, 0.09, 0.3, 0.8));
    v.push(l_shape("l_block", 0.12, 0.05, 0.04, 0.10, 0.3, 0.8));
    v.push(ObjectSpec::single("tennis_ball", Primitive::Sphere { radius: 0.033 }, 0.033, 0.058, 0.9));
    v.push(capsule("capsule", 0.025, 0.10, 0.2, 0.8));
    v
}

fn mustard_bottle() -> ObjectSpec {
    let mut o = ObjectSpec::cuboid("mustard_bottle", [0.058, 0.095, 0.150], 0.603, 0.8);
    o.parts.push(Part { pose: Pose::at(0.0, 0.0, 0.170), shape: Primitive::Cylinder { radius: 0.015, length: 0.04 } });
    o
}

fn pitcher() -> ObjectSpec {
    let mut o = ObjectSpec::cylinder("pitcher", 0.07, 0.24, 0.3, 0.7);
    o.parts.push(Part { pose: Pose::at(0.09, 0.0, 0.14), shape: Primitive::Box { size: [0.04, 0.02, 0.14] } });
    o
}

fn bottle(name: &str, r: f64, h: f64, neck_r: f64, neck_h: f64, mass: f64, mu: f64) -> ObjectSpec {
    let mut o = ObjectSpec::cylinder(name, r, h, mass, mu);
    o.parts.push(Part {
        pose: Pose::at(0.0, 0.0, h + neck_h / 2.0),
        shape: Primitive::Cylinder { radius: neck_r, length: neck_h },
    });
    o
}

fn mug(name: &str, r: f64, h: f64, mass: f64, mu: f64) -> ObjectSpec {
    let mut o = ObjectSpec::cylinder(name, r, h, mass, mu);
    o.parts.push(Part {
        pose: Pose::at(r + 0.012, 0.0, h / 2.0),
        shape: Primitive::Box { size: [0.024, 0.014, 0.6 * h] },
    });
    o
}

fn l_shape(name: &str, long: f64, width: f64, thick: f64, rise: f64, mass: f64, mu: f64) -> ObjectSpec {
    ObjectSpec {
        name: name.into(),
        parts: vec![
            Part { pose: Pose::at(0.0, 0.0, thick / 2.0), shape: Primitive::Box { size: [long, width, thick] } },
            Part {
                pose: Pose::at(-long / 2.0 + thick / 2.0, 0.0, thick + rise / 2.0),
                shape: Primitive::Box { size: [thick, width, rise] },
            },
        ],
        mass,
        friction: mu,
    }
}

/// A capsule lying along x (its stable pose).
fn capsule(name: &str, r: f64, len: f64, mass: f64, mu: f64) -> ObjectSpec {
    let along_x = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), FRAC_PI_2);
    let pose = Pose::from_iso(&Isometry3::from_parts(Vector3::new(0.0, 0.0, r).into(), along_x));
    ObjectSpec {
        name: name.into(),
        parts: vec![Part { pose, shape: Primitive::Capsule { radius: r, length: len } }],
        mass,
        friction: mu,
    }
}

/// `count` procedural objects in six families (box, cylinder, bottle, mug,
/// L-shape, capsule), sizes within the YCB-like range, density 250–900
/// kg/m³, friction 0.5–1.0. Deterministic for a seed; names are
/// `proc_<family>_<seed>_<index>`.
pub fn procedural(seed: u64, count: usize) -> Vec<ObjectSpec> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x6a70_705f_6f62_6a73);
    (0..count)
        .map(|i| {
            let mut u = |lo: f64, hi: f64| lo + (hi - lo) * rng.random::<f64>();
            let mu = u(0.5, 1.0);
            let density = u(250.0, 900.0);
            let (family, mut o) = match i % 6 {
                0 => ("box", ObjectSpec::cuboid("", [u(0.035, 0.08), u(0.05, 0.16), u(0.05, 0.22)], 1.0, mu)),
                1 => ("cylinder", ObjectSpec::cylinder("", u(0.025, 0.05), u(0.06, 0.22), 1.0, mu)),
                2 => ("bottle", bottle("", u(0.025, 0.04), u(0.10, 0.18), u(0.010, 0.016), u(0.03, 0.06), 1.0, mu)),
                3 => ("mug", mug("", u(0.03, 0.045), u(0.07, 0.11), 1.0, mu)),
                4 => ("lshape", l_shape("", u(0.08, 0.14), u(0.04, 0.07), u(0.025, 0.04), u(0.05, 0.12), 1.0, mu)),
                _ => ("capsule", capsule("", u(0.02, 0.035), u(0.05, 0.12), 1.0, mu)),
            };
            o.name = format!("proc_{family}_{seed}_{i:03}");
            o.mass = (density * o.volume()).clamp(0.05, 1.0);
            o
        })
        .collect()
}

/// The standard library: [`ycb_like`] plus 200 procedural objects of seed
/// 2026. Split by [`Split::of`]: about 170 training and 40 test objects.
pub fn standard_library() -> Vec<ObjectSpec> {
    let mut v = ycb_like();
    v.extend(procedural(2026, 200));
    v
}

/// The objects of `library` in `split`.
pub fn in_split(library: &[ObjectSpec], split: Split) -> Vec<ObjectSpec> {
    library.iter().filter(|o| o.split() == split).cloned().collect()
}
