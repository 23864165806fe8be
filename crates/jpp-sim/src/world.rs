//! The rapier world: tables (fixed), objects (dynamic), and the hand — a
//! kinematic palm driven along a path, fingers as dynamic links on
//! revolute joints driven by velocity motors with torque limits, so that
//! they stop when they meet something.
//!
//! Solver settings follow DESIGN.md §6: 8 solver iterations, dt = 1/240 s,
//! motor gain 1000 capped by the torque limit; with rapier's defaults the
//! fingers do not squeeze and objects slip. Contact recycling is off (see
//! [`SimWorld::new`]).

use jpp_core::robot::Geometry;
use nalgebra::{Isometry3, Vector3};
use rapier3d::dynamics::SpringCoefficients;
use rapier3d::dynamics::{
    GenericJointBuilder, ImpulseJointHandle, JointAxesMask, JointAxis, MotorModel, RigidBodyBuilder, RigidBodyHandle,
};
use rapier3d::geometry::{
    ActiveCollisionTypes, ColliderBuilder, ColliderHandle, ContactManifold, Group, InteractionGroups,
    InteractionTestMode,
};
use rapier3d::math::{Rotation as RRot, Vector as RVec};
use rapier3d::pipeline::PhysicsWorld;
use serde::{Deserialize, Serialize};

use crate::hand::HandModel;
use crate::pose::{from_rapier, to_rapier, to_rvec};
use crate::scene::Scene;
use crate::solid::{self, Solid};
use crate::{Error, Result};

/// Physics and actuation settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SimParams {
    /// Time step (s).
    pub dt: f64,
    /// Solver iterations per step.
    pub solver_iterations: usize,
    /// Finger flexion speed while closing or opening (rad/s).
    pub finger_speed: f64,
    /// Largest torque of a flexion motor (N·m).
    pub flex_torque: f64,
    /// Largest torque of a distal motor (N·m).
    pub distal_torque: f64,
    /// Velocity-motor gain (rapier's `factor`).
    pub motor_gain: f64,
    /// Mass of each finger link (kg).
    pub link_mass: f64,
    /// Natural frequency of contacts (Hz; rapier's default is 30).
    pub contact_frequency: f64,
    /// Extra solver iterations for the finger links (their joints carry
    /// the object's weight to the kinematic palm), and for every object
    /// body (a held one is in those contacts).
    pub finger_extra_iterations: usize,
    /// Solve friction in rapier's position-correction (bias) pass too.
    /// rapier 0.36 leaves it out by default, for tall stacks; then a held
    /// object creeps down between the fingers, about 2 mm/s for a box
    /// pinched at its middle, though its weight is well inside the
    /// friction cone (`crates/jpp-sim/tests/grasp.rs` measures it).
    pub friction_in_bias_pass: bool,
}

impl SimParams {
    /// Every setting in a range rapier and the hand can work with: a
    /// negative finger speed would open the hand where it should close,
    /// and a zero mass or contact frequency makes rapier's solver divide by
    /// zero.
    pub fn validate(&self) -> Result<()> {
        // (At most 0.02 s a step for the grasps to be physical; at least
        // 1e-5 s, or a second of motion is more steps than a run can take.)
        if !(self.dt >= 1e-5 && self.dt <= 0.02) {
            return Err(Error::Invalid(format!("sim params: dt must be in [1e-5, 0.02] s, got {}", self.dt)));
        }
        if !(1..=1000).contains(&self.solver_iterations) || self.finger_extra_iterations > 1000 {
            return Err(Error::Invalid(format!(
                "sim params: solver_iterations must be 1–1000 and finger_extra_iterations at most 1000, got {} and {}",
                self.solver_iterations, self.finger_extra_iterations
            )));
        }
        for (name, v) in [
            ("finger_speed", self.finger_speed),
            ("flex_torque", self.flex_torque),
            ("distal_torque", self.distal_torque),
            ("motor_gain", self.motor_gain),
            ("link_mass", self.link_mass),
            ("contact_frequency", self.contact_frequency),
        ] {
            // rapier takes them as f32: a value that rounds to 0 there is 0.
            if !(v.is_finite() && v >= MIN_PARAM) {
                return Err(Error::Invalid(format!("sim params: {name} must be finite and ≥ {MIN_PARAM}, got {v}")));
            }
        }
        Ok(())
    }
}

/// The least value of a [`SimParams`] speed, torque, gain, mass or
/// frequency.
pub const MIN_PARAM: f64 = 1e-6;

impl Default for SimParams {
    fn default() -> Self {
        Self {
            dt: 1.0 / 240.0,
            solver_iterations: 8,
            finger_speed: 2.0,
            flex_torque: 0.6,
            distal_torque: 0.3,
            motor_gain: 1000.0,
            link_mass: 0.05,
            finger_extra_iterations: 16,
            contact_frequency: 30.0,
            friction_in_bias_pass: true,
        }
    }
}

/// Distal servo stiffness (N·m/rad) and damping (N·m·s/rad).
const DISTAL_STIFFNESS: f32 = 20.0;
const DISTAL_DAMPING: f32 = 0.2;

const TABLES: Group = Group::GROUP_1;
const OBJECTS: Group = Group::GROUP_2;
const HAND: Group = Group::GROUP_3;

fn groups(member: Group, filter: Group) -> InteractionGroups {
    InteractionGroups::new(member, filter, InteractionTestMode::And)
}

struct FingerBodies {
    proximal: RigidBodyHandle,
    flex: ImpulseJointHandle,
    distal_joint: ImpulseJointHandle,
    distal_ratio: f64,
    /// Flexion joint frames in the palm and in the proximal link.
    flex_frames: (Isometry3<f64>, Isometry3<f64>),
}

struct HandBodies {
    palm: RigidBodyHandle,
    fingers: Vec<FingerBodies>,
    /// The palm's, then the fingers'.
    colliders: Vec<ColliderHandle>,
    /// How many of `colliders` are the palm's.
    palm_colliders: usize,
}

/// A scene in rapier, with an optional hand.
pub struct SimWorld {
    /// The rapier world (public for inspection; prefer the methods).
    pub world: PhysicsWorld,
    params: SimParams,
    objects: Vec<(RigidBodyHandle, Vec<ColliderHandle>)>,
    tables: Vec<ColliderHandle>,
    hand: Option<HandBodies>,
    time: f64,
}

/// A collider for a URDF geometry (meshes are refused: the bundled hand
/// uses primitives only).
fn geometry_collider(g: &Geometry) -> Result<ColliderBuilder> {
    use std::f64::consts::FRAC_PI_2;
    let to_z = rapier3d::math::Pose::rotation(RVec::X * FRAC_PI_2 as f32);
    Ok(match g {
        Geometry::Box { half_extents: h } => ColliderBuilder::cuboid(h.x as f32, h.y as f32, h.z as f32),
        Geometry::Cylinder { radius, length } => {
            ColliderBuilder::cylinder(*length as f32 / 2.0, *radius as f32).position(to_z)
        }
        Geometry::Capsule { radius, length } => ColliderBuilder::capsule_z(*length as f32 / 2.0, *radius as f32),
        Geometry::Sphere { radius } => ColliderBuilder::ball(*radius as f32),
        Geometry::Mesh { path, .. } => {
            return Err(Error::Invalid(format!("hand link mesh {} is not supported by jpp-sim", path.display())));
        }
    })
}

/// The rotation taking +x to `axis` (rapier's revolute joints turn about
/// their frames' x axis).
fn x_to(axis: &Vector3<f64>) -> Isometry3<f64> {
    let r = RRot::from_rotation_arc(RVec::X, to_rvec(&axis.normalize()));
    from_rapier(&rapier3d::math::Pose::from_rotation(r))
}

impl SimWorld {
    /// Builds the world of a scene: gravity along −z, tables fixed,
    /// objects dynamic at their poses.
    pub fn new(scene: &Scene, params: &SimParams) -> Result<Self> {
        scene.validate()?;
        params.validate()?;
        let mut world = PhysicsWorld::new();
        world.gravity = RVec::new(0.0, 0.0, -9.81);
        world.integration_parameters.dt = params.dt as f32;
        world.integration_parameters.num_solver_iterations = params.solver_iterations;
        // rapier 0.36 reuses a pair's contacts while the pair has moved less
        // than 0.05 × length_unit (5 cm at the default 1 m unit) since its
        // last full update. Fingers sliding along an object move less than
        // that and would keep pushing on stale contact points, so every
        // pair is recomputed every step.
        world.integration_parameters.contact_recycling = false;
        world.integration_parameters.friction_in_bias_pass = params.friction_in_bias_pass;
        // Contacts are springs scaled by the bodies' masses; with 50 g
        // finger links rapier's default (30 Hz) lets a squeezing fingertip
        // sink ~5 mm into the object. A stiffer contact keeps it on the
        // surface.
        world.integration_parameters.contact_softness = SpringCoefficients::new(params.contact_frequency as f32, 10.0);
        let mut tables = Vec::new();
        for t in &scene.tables {
            let h = t.half_extents();
            let c = ColliderBuilder::cuboid(h[0] as f32, h[1] as f32, h[2] as f32)
                .position(to_rapier(&t.box_pose()))
                .friction(t.friction as f32)
                .collision_groups(groups(TABLES, OBJECTS | HAND));
            tables.push(world.insert_collider(c, None));
        }
        let mut objects = Vec::new();
        for o in &scene.objects {
            let body = world.insert_body(
                RigidBodyBuilder::dynamic()
                    .pose(to_rapier(&o.pose.iso()))
                    .can_sleep(false)
                    .additional_solver_iterations(params.finger_extra_iterations),
            );
            let shapes = o.object.sim_shapes();
            let total: f64 = shapes.iter().map(|s| s.volume).sum();
            let mut cs = Vec::new();
            for s in shapes {
                let part_mass = o.object.mass * s.volume / total;
                let with = if s.tables_only { TABLES } else { TABLES | OBJECTS | HAND };
                let c = ColliderBuilder::new(s.shape)
                    .position(to_rapier(&s.pose))
                    .mass(part_mass as f32)
                    .friction(o.object.friction as f32)
                    .collision_groups(groups(OBJECTS, with));
                cs.push(world.insert_collider(c, Some(body)));
            }
            objects.push((body, cs));
        }
        Ok(Self { world, params: params.clone(), objects, tables, hand: None, time: 0.0 })
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The settings.
    pub fn params(&self) -> &SimParams {
        &self.params
    }

    /// Adds the hand with its palm at `palm` (world), fingers straight
    /// (zero flexion) at the given preshape.
    pub fn add_hand(&mut self, hand: &HandModel, palm: &Isometry3<f64>, preshape: f64) -> Result<()> {
        if self.hand.is_some() {
            return Err(Error::Invalid("the world already has a hand".into()));
        }
        let [lo, hi] = hand.preshape_limits;
        if !(preshape.is_finite() && preshape >= lo - 1e-9 && preshape <= hi + 1e-9) {
            return Err(Error::Invalid(format!("preshape {preshape} outside [{lo}, {hi}]")));
        }
        let p = &self.params;
        let hand_groups = groups(HAND, TABLES | OBJECTS);
        let w = &mut self.world;
        let palm_body = w.insert_body(RigidBodyBuilder::kinematic_position_based().pose(to_rapier(palm)));
        let mut colliders = Vec::new();
        // rapier computes no contacts between a kinematic body and a fixed
        // one by default: without these types the palm would pass through
        // a table unseen. They add contacts to detect, not forces (neither
        // body moves for the solver).
        let palm_types = ActiveCollisionTypes::default() | ActiveCollisionTypes::KINEMATIC_FIXED;
        for (x, g) in &hand.palm {
            let c = geometry_collider(g)?;
            let local = to_rapier(x) * c.position;
            let c = c.position(local).collision_groups(hand_groups).active_collision_types(palm_types);
            colliders.push(w.insert_collider(c, Some(palm_body)));
        }
        let palm_colliders = colliders.len();
        let mut fingers = Vec::new();
        for f in &hand.fingers {
            let links = [(&f.proximal, f.flex_axis, f.flex_limits), (&f.distal, f.distal_axis, f.distal_limits)];
            let x_pp = f.base(preshape); // palm → proximal
            let x_pd = x_pp * f.distal_origin; // palm → distal
            let mut bodies = Vec::new();
            for (shapes, x_link) in [(links[0].0, x_pp), (links[1].0, x_pd)] {
                let b = w.insert_body(
                    RigidBodyBuilder::dynamic()
                        .pose(to_rapier(&(palm * x_link)))
                        .can_sleep(false)
                        .additional_solver_iterations(p.finger_extra_iterations),
                );
                let n = shapes.len().max(1) as f64;
                for (x, g) in shapes {
                    let c = geometry_collider(g)?;
                    let local = to_rapier(x) * c.position;
                    let c =
                        c.position(local).mass((p.link_mass / n) as f32).friction(1.0).collision_groups(hand_groups);
                    colliders.push(w.insert_collider(c, Some(b)));
                }
                bodies.push(b);
            }
            let mut joint = |parent, child, frame_in_parent: Isometry3<f64>, axis: Vector3<f64>, lim: [f64; 2], tq| {
                let a = x_to(&axis);
                let j = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
                    .local_frame1(to_rapier(&(frame_in_parent * a)))
                    .local_frame2(to_rapier(&a))
                    .limits(JointAxis::AngX, [lim[0] as f32, lim[1] as f32])
                    .motor_model(JointAxis::AngX, MotorModel::ForceBased)
                    .motor_velocity(JointAxis::AngX, 0.0, p.motor_gain as f32)
                    .motor_max_force(JointAxis::AngX, tq as f32)
                    .contacts_enabled(false);
                w.insert_impulse_joint(parent, child, j)
            };
            let flex = joint(palm_body, bodies[0], x_pp, f.flex_axis.into_inner(), f.flex_limits, p.flex_torque);
            let distal_joint = joint(
                bodies[0],
                bodies[1],
                f.distal_origin,
                f.distal_axis.into_inner(),
                f.distal_limits,
                p.distal_torque,
            );
            let a = x_to(&f.flex_axis);
            fingers.push(FingerBodies {
                proximal: bodies[0],
                flex,
                distal_joint,
                distal_ratio: f.distal_ratio,
                flex_frames: (x_pp * a, a),
            });
        }
        self.hand = Some(HandBodies { palm: palm_body, fingers, colliders, palm_colliders });
        Ok(())
    }

    /// Sets every finger's flexion speed (rad/s; positive closes). The
    /// distal joints follow the flexion at their coupling ratio (see
    /// [`SimWorld::step`]).
    pub fn drive_fingers(&mut self, speed: f64) {
        let Some(h) = &self.hand else { return };
        for f in &h.fingers {
            if let Some(joint) = self.world.impulse_joints.get_mut(f.flex, true) {
                joint.data.set_motor_velocity(JointAxis::AngX, speed as f32, self.params.motor_gain as f32);
            }
        }
    }

    /// The tendon coupling: each distal joint is servoed (a stiff,
    /// torque-limited position motor) to `ratio × flexion`, so that a
    /// blocked distal link bends back instead of levering the proximal
    /// link open, as independent motors would.
    fn couple_distal_joints(&mut self) {
        let angles = self.finger_angles();
        let Some(h) = &self.hand else { return };
        for (f, a) in h.fingers.iter().zip(angles) {
            if let Some(joint) = self.world.impulse_joints.get_mut(f.distal_joint, true) {
                let target = (f.distal_ratio * a) as f32;
                joint.data.set_motor_position(JointAxis::AngX, target, DISTAL_STIFFNESS, DISTAL_DAMPING);
            }
        }
    }

    /// Flexion angles of the fingers (radians), measured from the bodies.
    pub fn finger_angles(&self) -> Vec<f64> {
        let Some(h) = &self.hand else { return vec![] };
        let palm = self.palm_pose().unwrap_or_else(Isometry3::identity);
        h.fingers
            .iter()
            .filter_map(|f| {
                let prox = from_rapier(self.world.bodies.get(f.proximal)?.position());
                let rel = (palm * f.flex_frames.0).inverse() * (prox * f.flex_frames.1);
                let s = rel.rotation.scaled_axis();
                Some(s.x)
            })
            .collect()
    }

    /// Pose of the palm (world).
    pub fn palm_pose(&self) -> Option<Isometry3<f64>> {
        let h = self.hand.as_ref()?;
        Some(from_rapier(self.world.bodies.get(h.palm)?.position()))
    }

    /// Height of the hand's lowest point (world z, of its colliders'
    /// bounding boxes: exact for boxes and cylinders); None without a hand.
    pub fn hand_lowest_z(&self) -> Option<f64> {
        let h = self.hand.as_ref()?;
        h.colliders
            .iter()
            .filter_map(|&c| self.world.colliders.get(c))
            .map(|c| f64::from(c.compute_aabb().mins.z))
            .reduce(f64::min)
    }

    /// Where the kinematic palm must be after the next step.
    pub fn set_palm_target(&mut self, pose: &Isometry3<f64>) {
        if let Some(h) = &self.hand
            && let Some(b) = self.world.bodies.get_mut(h.palm)
        {
            b.set_next_kinematic_position(to_rapier(pose));
        }
    }

    /// One physics step (the distal joints' servo targets are updated first).
    pub fn step(&mut self) {
        self.couple_distal_joints();
        self.world.step();
        self.time += self.params.dt;
    }

    /// Steps for `seconds` with the palm held where it is.
    pub fn wait(&mut self, seconds: f64) {
        let hold = self.palm_pose();
        for _ in 0..steps(seconds, self.params.dt) {
            if let Some(x) = &hold {
                self.set_palm_target(x);
            }
            self.step();
        }
    }

    /// Pose of scene object `i` (world).
    pub fn object_pose(&self, i: usize) -> Isometry3<f64> {
        self.world.bodies.get(self.objects[i].0).map_or(Isometry3::identity(), |b| from_rapier(b.position()))
    }

    /// Poses of every scene object, in the scene's order (world).
    pub fn object_poses(&self) -> Vec<Isometry3<f64>> {
        (0..self.num_objects()).map(|i| self.object_pose(i)).collect()
    }

    /// Speed of scene object `i`'s centre of mass (m/s).
    pub fn object_speed(&self, i: usize) -> f64 {
        self.world.bodies.get(self.objects[i].0).map_or(0.0, |b| b.linvel().length() as f64)
    }

    /// Number of scene objects.
    pub fn num_objects(&self) -> usize {
        self.objects.len()
    }

    fn touching(&self, a: &[ColliderHandle], b: &[ColliderHandle]) -> bool {
        self.touching_where(a, b, |_| true)
    }

    /// Whether a collider of `a` touches one of `b` in a contact manifold
    /// that `keep` accepts.
    fn touching_where(
        &self,
        a: &[ColliderHandle],
        b: &[ColliderHandle],
        keep: impl Fn(&ContactManifold) -> bool,
    ) -> bool {
        a.iter().any(|&ca| {
            self.world.narrow_phase.contact_pairs_with(ca).any(|pair| {
                let other = if pair.collider1 == ca { pair.collider2 } else { pair.collider1 };
                b.contains(&other) && pair.manifolds().iter().any(|m| keep(m) && manifold_touches(m))
            })
        })
    }

    /// Colliders of the tables and of every object but `i`.
    fn scene_but(&self, i: usize) -> Vec<ColliderHandle> {
        self.objects
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != i)
            .flat_map(|(_, (_, cs))| cs.iter().copied())
            .chain(self.tables.iter().copied())
            .collect()
    }

    /// True if object `i` touches the hand.
    pub fn hand_touches(&self, i: usize) -> bool {
        self.hand.as_ref().is_some_and(|h| self.touching(&self.objects[i].1, &h.colliders))
    }

    /// True if any part of the hand touches a table.
    pub fn hand_touches_a_table(&self) -> bool {
        self.hand.as_ref().is_some_and(|h| self.touching(&h.colliders, &self.tables))
    }

    /// True if any part of the hand touches an object or a table.
    pub fn hand_in_contact(&self) -> bool {
        let Some(h) = &self.hand else { return false };
        h.colliders.iter().any(|&c| self.world.narrow_phase.contact_pairs_with(c).any(touching))
    }

    /// How deep the palm is in a table, and in which (its index in the
    /// scene's tables), where it is deepest: `None` while it touches none
    /// (see [`hand_touches_a_table`](Self::hand_touches_a_table)).
    /// The depth is the shapes' penetration (the least distance that
    /// separates them; [`solid::signed_distance`], in double precision),
    /// negative while the palm is within [`TOUCH_DISTANCE`] of the table
    /// without touching it. The narrow phase's own contact
    /// points are not used for it: for the palm's cylinder in a table's
    /// thin box they can give the depth out through the table's bottom.
    pub fn palm_in_a_table(&self) -> Option<(usize, f64)> {
        let h = self.hand.as_ref()?;
        let colliders = &self.world.colliders;
        let mut deepest: Option<(usize, f64)> = None;
        for palm in h.colliders[..h.palm_colliders].iter().filter_map(|&c| colliders.get(c)) {
            let Ok(p) = Solid::of(palm.shape()) else { continue };
            let xp = from_rapier(palm.position());
            for (table, t) in self.tables.iter().enumerate().filter_map(|(i, &c)| Some((i, colliders.get(c)?))) {
                let Ok(tb) = Solid::of(t.shape()) else { continue };
                // Touching: within the touch distance, as the narrow phase counts it.
                let depth = -solid::signed_distance(&p, &xp, &tb, &from_rapier(t.position()));
                if depth > -TOUCH_DISTANCE && deepest.is_none_or(|(_, d)| depth > d) {
                    deepest = Some((table, depth));
                }
            }
        }
        deepest
    }

    /// The contact force on the hand from objects and tables in the last
    /// step (N): the sum of the magnitudes of its contacts' normal impulses
    /// over the time step. Unlike a wrist sensor's net force, a squeeze
    /// adds up instead of cancelling; on an approach, before the fingers
    /// close, it is the push back. The kinematic palm meeting a fixed table
    /// makes no impulse in rapier (neither moves): that contact is in
    /// [`palm_in_a_table`](Self::palm_in_a_table), not in this force.
    pub fn hand_contact_force(&self) -> f64 {
        let Some(h) = &self.hand else { return 0.0 };
        let impulse: f64 = h
            .colliders
            .iter()
            .flat_map(|&c| self.world.narrow_phase.contact_pairs_with(c))
            .map(|p| p.total_impulse_magnitude() as f64)
            .sum();
        impulse / self.params.dt
    }

    /// True if object `i` touches a table or another object.
    pub fn object_touches_scene(&self, i: usize) -> bool {
        self.touching(&self.objects[i].1, &self.scene_but(i))
    }

    /// True if object `i` bears on a table or another object: a touching
    /// contact whose normal is within 45° of vertical, as a descent's
    /// force sensor would feel it. A contact on the object's side (a
    /// neighbour it slides past) does not count.
    pub fn object_lands(&self, i: usize) -> bool {
        self.touching_where(&self.objects[i].1, &self.scene_but(i), |m| {
            m.data.normal.z.abs() as f64 >= std::f64::consts::FRAC_1_SQRT_2
        })
    }

    /// True if object `i` touches any table.
    pub fn on_a_table(&self, i: usize) -> bool {
        self.touching(&self.objects[i].1, &self.tables)
    }
}

/// Contact points closer than this count as touching (metres). rapier
/// also reports speculative contacts centimetres apart as "active".
pub const TOUCH_DISTANCE: f64 = 0.001;

fn touching(pair: &rapier3d::geometry::ContactPair) -> bool {
    pair.manifolds().iter().any(manifold_touches)
}

fn manifold_touches(m: &ContactManifold) -> bool {
    m.points.iter().any(|p| (p.dist as f64) < TOUCH_DISTANCE)
}

fn steps(seconds: f64, dt: f64) -> usize {
    (seconds / dt).round().max(1.0) as usize
}
