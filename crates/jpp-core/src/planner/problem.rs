//! The paper's Eq. 4 as a [`Problem`]: decision vector
//! `z = [q_g | s | q_p | q_pg | q_pp]` (grasp arm joints, preshape, place
//! arm joints, pre-grasp and pre-place arm joints; 4n + 1 values), the
//! grasp and placement costs, and the named constraints.
//!
//! Kinematics: `X_WP_g = FK(q_g)`, `X_WP_p = FK(q_p)`; the object rides in
//! the hand, so the place transform is `T = X_WP_p · X_WP_g⁻¹` and the
//! object's place pose `X_WO_p = T · X_WO` (X_WO: its frame as seen). A
//! perturbation `dz` moves the placed object rigidly with angular velocity
//! `ω = ω_p − R_T ω_g` and origin velocity
//! `dc' = v_p + ω_p × (c' − t_p) − R_T (v_g + ω_g × (c − t_g))`
//! (v, ω the palm's Jacobians at grasp and place): the 3 × N matrices `jw`
//! and `jc` of [`Kin`]. Every placed point `x'` then moves by
//! `dc' + ω × (x' − c')`, which is how each placement cost and constraint
//! gets its gradient.

use std::cell::RefCell;
use std::rc::Rc;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use nalgebra::{Isometry3, Matrix3xX, Point3, Vector3};

use super::PlannerOptions;
use super::costs::{PlaceCost, PoseGradient};
use super::robot::{HandArm, SpherePoses};
use super::scene::{SceneModel, scene_distance};
use crate::grasp::{CONFIG_DIM, Encoding, GraspConfig, GraspModel, Mixture};
use crate::sdf::Sdf;
use crate::solver::{Constraint, Cost, Problem};
use crate::{Error, Result};

/// Source of [`Shared::id`]s.
static NEXT_ID: AtomicU64 = AtomicU64::new(1);

/// A fresh id for a [`Shared`].
pub(crate) fn next_id() -> u64 {
    NEXT_ID.fetch_add(1, Ordering::Relaxed)
}

/// A cached value: (Shared id, the point it was computed at, the value).
type Cached<T> = (u64, Vec<f64>, Rc<T>);

thread_local! {
    /// The last kinematics computed on this thread: the solver evaluates
    /// every cost and constraint at the same z in a row.
    static KIN: RefCell<Option<Cached<Kin>>> = const { RefCell::new(None) };
    /// The last two sphere evaluations (at the grasp and at the place).
    static SPHERES: RefCell<Vec<Cached<SpherePoses>>> = const { RefCell::new(Vec::new()) };
}

/// Everything the costs and constraints read.
pub(crate) struct Shared {
    /// Unique per request: the key of the per-thread caches.
    pub id: u64,
    pub robot: HandArm,
    pub scene: SceneModel,
    pub model: Arc<GraspModel>,
    pub encoding: Encoding,
    pub mixture: Mixture,
    /// Lowest prior log-density a grasp may have.
    pub prior_floor: f64,
    pub cost: Arc<dyn PlaceCost>,
    pub opts: PlannerOptions,
}

impl Shared {
    /// The SDF clearance of the placed object's points for this task.
    pub fn object_clearance(&self) -> f64 {
        if self.cost.rests_on_the_scene() { self.opts.stack_clearance } else { self.opts.object_clearance }
    }
}

/// Index ranges of z.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Layout {
    pub n: usize,
}

impl Layout {
    pub fn len(&self) -> usize {
        4 * self.n + 1
    }
    pub fn qg<'a>(&self, z: &'a [f64]) -> &'a [f64] {
        &z[..self.n]
    }
    pub fn s(&self, z: &[f64]) -> f64 {
        z[self.n]
    }
    pub fn qp<'a>(&self, z: &'a [f64]) -> &'a [f64] {
        &z[self.n + 1..2 * self.n + 1]
    }
    /// The pre-grasp configuration.
    pub fn qpg<'a>(&self, z: &'a [f64]) -> &'a [f64] {
        &z[2 * self.n + 1..3 * self.n + 1]
    }
    /// The pre-place configuration.
    pub fn qpp<'a>(&self, z: &'a [f64]) -> &'a [f64] {
        &z[3 * self.n + 1..]
    }
    /// Variables of the grasp side: [q_g | s].
    pub fn grasp_span(&self) -> usize {
        self.n + 1
    }
    /// Variables that place the object: [q_g | s | q_p].
    pub fn pair_span(&self) -> usize {
        2 * self.n + 1
    }
    /// First index of the pre-grasp and pre-place blocks.
    pub fn pre_offset(&self, place: bool) -> usize {
        if place { 3 * self.n + 1 } else { 2 * self.n + 1 }
    }
    pub fn join(&self, qg: &[f64], s: f64, qp: &[f64], qpg: &[f64], qpp: &[f64]) -> Vec<f64> {
        let mut z = qg.to_vec();
        z.push(s);
        z.extend_from_slice(qp);
        z.extend_from_slice(qpg);
        z.extend_from_slice(qpp);
        z
    }
}

/// Grasp and place frames at z, and the placed object's motion Jacobians.
pub(crate) struct Kin {
    pub xg: Isometry3<f64>,
    pub xp: Isometry3<f64>,
    /// Place transform T (seen → placed).
    pub t: Isometry3<f64>,
    /// Object pose at the place.
    pub pose: Isometry3<f64>,
    /// ∂ω/∂z (3 × N).
    pub jw: Matrix3xX<f64>,
    /// ∂c'/∂z (3 × N).
    pub jc: Matrix3xX<f64>,
    /// Columns that move the object (q_g, s, q_p: the first 2n + 1).
    pub moving: usize,
}

impl Shared {
    pub fn layout(&self) -> Layout {
        Layout { n: self.robot.dof() }
    }

    /// [`Kin`] at z, from this thread's cache when z was the last point.
    pub fn kin(&self, z: &[f64]) -> Result<Rc<Kin>> {
        if let Some(k) =
            KIN.with_borrow(|c| c.as_ref().filter(|(id, x, _)| *id == self.id && x == z).map(|c| c.2.clone()))
        {
            return Ok(k);
        }
        let k = Rc::new(self.kin_uncached(z)?);
        KIN.with_borrow_mut(|c| *c = Some((self.id, z.to_vec(), k.clone())));
        Ok(k)
    }

    /// The robot's spheres at (q, s), cached per thread.
    pub fn spheres(&self, q: &[f64], s: f64) -> Result<Rc<SpherePoses>> {
        let mut key = q.to_vec();
        key.push(s);
        if let Some(p) =
            SPHERES.with_borrow(|c| c.iter().find(|(id, x, _)| *id == self.id && *x == key).map(|c| c.2.clone()))
        {
            return Ok(p);
        }
        let mut sp = SpherePoses::default();
        self.robot.spheres(q, s, &mut sp)?;
        let sp = Rc::new(sp);
        SPHERES.with_borrow_mut(|c| {
            if c.len() >= 2 {
                c.remove(0);
            }
            c.push((self.id, key, sp.clone()));
        });
        Ok(sp)
    }

    fn kin_uncached(&self, z: &[f64]) -> Result<Kin> {
        let l = self.layout();
        let n = l.n;
        let (xg, lin_g, ang_g) = self.robot.palm_jacobian(l.qg(z))?;
        let (xp, lin_p, ang_p) = self.robot.palm_jacobian(l.qp(z))?;
        let t = xp * xg.inverse();
        let seen = self.scene.object.frame.pose;
        let pose = t * seen;
        let rt = t.rotation.to_rotation_matrix();
        let (c, cp) = (seen.translation.vector, pose.translation.vector);
        let (tg, tp) = (xg.translation.vector, xp.translation.vector);
        let mut jw = Matrix3xX::zeros(l.pair_span());
        let mut jc = Matrix3xX::zeros(l.pair_span());
        for j in 0..n {
            let (wg, vg): (Vector3<f64>, Vector3<f64>) = (ang_g.column(j).into(), lin_g.column(j).into());
            let (wp, vp): (Vector3<f64>, Vector3<f64>) = (ang_p.column(j).into(), lin_p.column(j).into());
            jw.set_column(j, &(-(rt * wg)));
            jw.set_column(n + 1 + j, &wp);
            jc.set_column(j, &(-(rt * (vg - (c - tg).cross(&wg)))));
            jc.set_column(n + 1 + j, &(vp - (cp - tp).cross(&wp)));
        }
        Ok(Kin { xg, xp, t, pose, jw, jc, moving: 2 * n + 1 })
    }

    /// Placed collision points of the object.
    pub fn placed_points(&self, t: &Isometry3<f64>) -> Vec<Point3<f64>> {
        self.scene.object.points.iter().map(|p| t * p).collect()
    }

    /// The grasp configuration vector at q_g, s.
    pub fn grasp_config(&self, xg: &Isometry3<f64>, s: f64) -> [f64; CONFIG_DIM] {
        GraspConfig::from_world(&self.scene.object.frame, xg, s).to_vector()
    }
}

impl Kin {
    /// Adds `coef · ∂(value at placed point x)/∂z` to `row`, for `∂value/∂x = g`.
    fn point_row(&self, x: &Point3<f64>, g: &Vector3<f64>, coef: f64, row: &mut [f64]) {
        let r = (x.coords - self.pose.translation.vector).cross(g);
        // Only q_g, s and q_p move the placed object.
        for (k, out) in row.iter_mut().enumerate().take(self.moving) {
            *out += coef * (g.dot(&self.jc.column(k)) + r.dot(&self.jw.column(k)));
        }
    }

    fn pose_row(&self, grad: &PoseGradient, coef: f64, row: &mut [f64]) {
        for (k, out) in row.iter_mut().enumerate().take(self.moving) {
            *out += coef * (grad.force.dot(&self.jc.column(k)) + grad.torque.dot(&self.jw.column(k)));
        }
    }
}

/// `coef · ∂f/∂z` into `grad` for a function f of the grasp configuration
/// with `∂f/∂v = g`, through FK(q_g); returns the configuration.
fn grasp_chain(
    sh: &Shared,
    z: &[f64],
    coef: f64,
    grad_of: impl FnOnce(&[f64; CONFIG_DIM]) -> Option<(f64, [f64; CONFIG_DIM])>,
    grad: &mut [f64],
) -> f64 {
    let l = sh.layout();
    grad.fill(0.0);
    let Ok((xg, lin, ang)) = sh.robot.palm_jacobian(l.qg(z)) else { return f64::NAN };
    let v = sh.grasp_config(&xg, l.s(z));
    let Some((value, g)) = grad_of(&v) else { return f64::NAN };
    let ro = sh.scene.object.frame.pose.rotation.to_rotation_matrix();
    let rot = xg.rotation.to_rotation_matrix();
    let (a, nn) = (rot * Vector3::x(), rot * Vector3::z());
    // In the world: d p_O = R_Oᵀ v, d a_O = R_Oᵀ (ω × a), d n_O = R_Oᵀ (ω × n).
    let (gp, ga, gn) =
        (ro * Vector3::new(g[0], g[1], g[2]), ro * Vector3::new(g[3], g[4], g[5]), ro * Vector3::new(g[6], g[7], g[8]));
    for (j, out) in grad.iter_mut().enumerate().take(l.n) {
        let (vj, wj): (Vector3<f64>, Vector3<f64>) = (lin.column(j).into(), ang.column(j).into());
        *out = coef * (gp.dot(&vj) + ga.dot(&wj.cross(&a)) + gn.dot(&wj.cross(&nn)));
    }
    grad[l.n] = coef * g[9];
    coef * value
}

/// −w ln F(grasp) through FK(q_g).
struct GraspCost(Arc<Shared>);

impl Cost for GraspCost {
    fn num_vars(&self) -> usize {
        self.0.layout().grasp_span()
    }
    fn eval(&self, z: &[f64], grad: &mut [f64]) -> f64 {
        let sh = &self.0;
        grasp_chain(
            sh,
            z,
            -sh.opts.grasp_weight,
            |v| sh.model.head(&sh.encoding, &[*v]).ok().map(|o| (o[0].log_success(), o[0].log_success_grad())),
            grad,
        )
    }
}

/// ln F(grasp) kept above ln(min_grasp_probability): however much the
/// placement gains, the grasp must stay one the classifier believes in.
struct GraspConfidence(Arc<Shared>);

impl Constraint for GraspConfidence {
    fn num_vars(&self) -> usize {
        self.0.layout().grasp_span()
    }
    fn num_outputs(&self) -> usize {
        1
    }
    fn eval(&self, z: &[f64], values: &mut [f64], jac: &mut [f64]) {
        let sh = &self.0;
        values[0] = grasp_chain(
            sh,
            z,
            1.0,
            |v| sh.model.head(&sh.encoding, &[*v]).ok().map(|o| (o[0].log_success(), o[0].log_success_grad())),
            jac,
        );
    }
}

/// −w ln p(grasp) under the MDN prior: the grasp method's MAP objective
/// (Lu et al. 2020) adds the prior to the classifier's log-likelihood.
struct GraspPriorCost(Arc<Shared>);

impl Cost for GraspPriorCost {
    fn num_vars(&self) -> usize {
        self.0.layout().grasp_span()
    }
    fn eval(&self, z: &[f64], grad: &mut [f64]) -> f64 {
        let sh = &self.0;
        grasp_chain(sh, z, -sh.opts.prior_weight, |v| Some(sh.mixture.log_density_grad(v)), grad)
    }
}

/// The grasp stays where the MDN prior has mass: its log-density, kept
/// above the level that holds `prior_mass` of the prior's samples. The
/// classifier is trustworthy only where it was trained, near such grasps.
struct GraspPrior(Arc<Shared>);

impl Constraint for GraspPrior {
    fn num_vars(&self) -> usize {
        self.0.layout().grasp_span()
    }
    fn num_outputs(&self) -> usize {
        1
    }
    fn eval(&self, z: &[f64], values: &mut [f64], jac: &mut [f64]) {
        let sh = &self.0;
        values[0] = grasp_chain(sh, z, 1.0, |v| Some(sh.mixture.log_density_grad(v)), jac);
    }
}

/// w · α · H(place pose).
struct PlaceTermCost(Arc<Shared>);

impl Cost for PlaceTermCost {
    fn num_vars(&self) -> usize {
        self.0.layout().pair_span()
    }
    fn eval(&self, z: &[f64], grad: &mut [f64]) -> f64 {
        let sh = &self.0;
        grad.fill(0.0);
        let Ok(k) = sh.kin(z) else { return f64::NAN };
        let pts = sh.placed_points(&k.t);
        let mut g = PoseGradient::default();
        let h = sh.cost.eval(&k.pose, &pts, &mut g);
        let w = sh.opts.place_weight * sh.cost.alpha();
        k.pose_row(&g, w, grad);
        w * h
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum PointKind {
    /// x and y of each placed point.
    Footprint,
    /// z of each placed point.
    AboveTable,
    /// Place-SDF distance of each placed point.
    Clearance,
}

struct PlacedPoints(Arc<Shared>, PointKind);

impl Constraint for PlacedPoints {
    fn num_vars(&self) -> usize {
        self.0.layout().pair_span()
    }
    fn num_outputs(&self) -> usize {
        let m = self.0.scene.object.points.len();
        if self.1 == PointKind::Footprint { 2 * m } else { m }
    }
    fn eval(&self, z: &[f64], values: &mut [f64], jac: &mut [f64]) {
        let sh = &self.0;
        let nv = self.num_vars();
        jac.fill(0.0);
        let Ok(k) = sh.kin(z) else {
            values.fill(f64::NAN);
            return;
        };
        for (i, p) in sh.placed_points(&k.t).iter().enumerate() {
            match self.1 {
                PointKind::Footprint => {
                    for a in 0..2 {
                        let r = 2 * i + a;
                        values[r] = p[a];
                        let mut g = Vector3::zeros();
                        g[a] = 1.0;
                        k.point_row(p, &g, 1.0, &mut jac[r * nv..(r + 1) * nv]);
                    }
                }
                PointKind::AboveTable => {
                    values[i] = p.z;
                    k.point_row(p, &Vector3::z(), 1.0, &mut jac[i * nv..(i + 1) * nv]);
                }
                PointKind::Clearance => {
                    let (d, g) = scene_distance(sh.scene.place_sdf.as_ref(), p, &sh.scene.options);
                    values[i] = d;
                    k.point_row(p, &g, 1.0, &mut jac[i * nv..(i + 1) * nv]);
                }
            }
        }
    }
}

/// The placed object's tilt, two rows. Upright tasks: roll and pitch
/// unchanged, the x and y components of `R_T e_z`. Free-orientation tasks
/// (`any_face`): on a face of its frame's box, the z components of its two
/// frame axes other than the one nearest vertical; which axis that is is
/// chosen at each evaluation (the rows jump only at 45° turns, far from a
/// feasible point).
struct Tilt {
    shared: Arc<Shared>,
    any_face: bool,
}

impl Constraint for Tilt {
    fn num_vars(&self) -> usize {
        self.shared.layout().pair_span()
    }
    fn num_outputs(&self) -> usize {
        2
    }
    fn eval(&self, z: &[f64], values: &mut [f64], jac: &mut [f64]) {
        let nv = self.num_vars();
        let Ok(k) = self.shared.kin(z) else {
            values.fill(f64::NAN);
            return;
        };
        if !self.any_face {
            let u = k.t.rotation * Vector3::z();
            values[0] = u.x;
            values[1] = u.y;
            for c in 0..nv {
                // d u = ω × u
                jac[c] = u.z * k.jw[(1, c)] - u.y * k.jw[(2, c)];
                jac[nv + c] = u.x * k.jw[(2, c)] - u.z * k.jw[(0, c)];
            }
            return;
        }
        let r = k.pose.rotation.to_rotation_matrix().into_inner();
        let up = (0..3).max_by(|&a, &b| r[(2, a)].abs().total_cmp(&r[(2, b)].abs())).unwrap_or(2);
        for (o, j) in (0..3).filter(|&j| j != up).enumerate() {
            values[o] = r[(2, j)];
            for c in 0..nv {
                // d R_zj = ω_x R_yj − ω_y R_xj
                jac[o * nv + c] = k.jw[(0, c)] * r[(1, j)] - k.jw[(1, c)] * r[(0, j)];
            }
        }
    }
}

/// Height of the placed object's origin above the table, for upright tasks.
struct RestHeight(Arc<Shared>);

impl Constraint for RestHeight {
    fn num_vars(&self) -> usize {
        self.0.layout().pair_span()
    }
    fn num_outputs(&self) -> usize {
        1
    }
    fn eval(&self, z: &[f64], values: &mut [f64], jac: &mut [f64]) {
        let Ok(k) = self.0.kin(z) else {
            values.fill(f64::NAN);
            return;
        };
        values[0] = k.pose.translation.z;
        for (c, out) in jac.iter_mut().enumerate() {
            *out = k.jc[(2, c)];
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum At {
    Grasp,
    Place,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Against {
    PlaceScene,
    GraspScene,
    Table,
    /// The plane the object stands on at the pick (hand spheres only).
    Support,
    /// The object where it stands (hand spheres only).
    Object,
}

/// Robot spheres against an obstacle: distance − radius per sphere.
struct Spheres {
    shared: Arc<Shared>,
    at: At,
    against: Against,
    /// Which spheres (indices into the robot's).
    which: Vec<usize>,
}

impl Constraint for Spheres {
    fn num_vars(&self) -> usize {
        match self.at {
            At::Grasp => self.shared.layout().grasp_span(),
            At::Place => self.shared.layout().pair_span(),
        }
    }
    fn num_outputs(&self) -> usize {
        self.which.len()
    }
    fn eval(&self, z: &[f64], values: &mut [f64], jac: &mut [f64]) {
        let sh = &self.shared;
        let l = sh.layout();
        let nv = self.num_vars();
        jac.fill(0.0);
        let (q, offset) = match self.at {
            At::Grasp => (l.qg(z), 0),
            At::Place => (l.qp(z), l.n + 1),
        };
        let Ok(sp) = sh.spheres(q, l.s(z)) else {
            values.fill(f64::NAN);
            return;
        };
        let w = l.n + 1;
        let sdf = |s: &Option<Sdf>, p: &Point3<f64>| scene_distance(s.as_ref(), p, &sh.scene.options);
        for (r, &i) in self.which.iter().enumerate() {
            let p = &sp.centers[i];
            let (d, g) = match self.against {
                Against::PlaceScene => sdf(&sh.scene.place_sdf, p),
                Against::GraspScene => sdf(&sh.scene.grasp_sdf, p),
                Against::Table => sh.scene.table.distance(p),
                Against::Support => (p.z - sh.scene.object.support_z, Vector3::z()),
                Against::Object => sdf(&sh.scene.object_sdf, p),
            };
            values[r] = d - sh.robot.radii()[i];
            let jr = &sp.jacobians[i * 3 * w..(i + 1) * 3 * w];
            let row = &mut jac[r * nv..(r + 1) * nv];
            for c in 0..w {
                let dz = g.x * jr[c] + g.y * jr[w + c] + g.z * jr[2 * w + c];
                let col = if c == l.n { l.n } else { offset + c };
                row[col] += dz;
            }
        }
    }
}

/// Where the hand must also be reachable: backed off from the grasp along
/// the palm's −x (pre-grasp), or raised above the place (pre-place).
/// The optimisation asks for `reach_slack` more than the motion uses, so
/// that the straight segment to the grasp (place) lies inside the reachable
/// workspace, away from the stretched-arm singularity at its boundary.
pub(crate) fn pre_pose(sh: &Shared, palm: &Isometry3<f64>, place: bool) -> Isometry3<f64> {
    let slack = sh.opts.reach_slack;
    if place {
        let up = Vector3::z() * (sh.opts.lift_height + slack);
        Isometry3::from_parts((palm.translation.vector + up).into(), palm.rotation)
    } else {
        palm * Isometry3::translation(-(sh.opts.pregrasp_distance + slack), 0.0, 0.0)
    }
}

/// `½ (tr R · I − R)`: how `½ vee(R − Rᵀ)` changes when R turns by ω on the left.
fn left_rate(r: &nalgebra::Matrix3<f64>) -> nalgebra::Matrix3<f64> {
    0.5 * (nalgebra::Matrix3::identity() * r.trace() - r)
}

/// The pre-grasp (or pre-place) configuration puts the palm at its pose:
/// position difference (3 rows) and `½ vee(R − Rᵀ)` of `R = R_pre R_targetᵀ` (3 rows).
struct PrePose(Arc<Shared>, bool);

impl Constraint for PrePose {
    fn num_vars(&self) -> usize {
        2 * self.0.layout().n
    }
    fn num_outputs(&self) -> usize {
        6
    }
    fn eval(&self, z: &[f64], values: &mut [f64], jac: &mut [f64]) {
        // z = [q (grasp or place) | q_pre]
        let sh = &self.0;
        let n = sh.layout().n;
        let nv = 2 * n;
        let place = self.1;
        jac.fill(0.0);
        let (base_col, pre_col) = (0, n);
        let (Ok((x, lin, ang)), Ok((xr, lin_r, ang_r))) =
            (sh.robot.palm_jacobian(&z[..n]), sh.robot.palm_jacobian(&z[n..]))
        else {
            values.fill(f64::NAN);
            return;
        };
        let target = pre_pose(sh, &x, place);
        let dp = xr.translation.vector - target.translation.vector;
        let r = (xr.rotation * target.rotation.inverse()).to_rotation_matrix().into_inner();
        let e = 0.5 * Vector3::new(r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)]);
        values[..3].copy_from_slice(dp.as_slice());
        values[3..].copy_from_slice(e.as_slice());
        let m_pre = left_rate(&r);
        let m_target = 0.5 * (nalgebra::Matrix3::identity() * r.trace() - r.transpose());
        // The pre-grasp point is fixed on the palm; the pre-place one is the
        // palm's position raised in the world, which turns with nothing.
        let lever = if place { Vector3::zeros() } else { target.translation.vector - x.translation.vector };
        for j in 0..n {
            let (v, w): (Vector3<f64>, Vector3<f64>) = (lin_r.column(j).into(), ang_r.column(j).into());
            let de = m_pre * w;
            let (vb, wb): (Vector3<f64>, Vector3<f64>) = (lin.column(j).into(), ang.column(j).into());
            let dt = vb + wb.cross(&lever);
            let de_t = m_target * wb;
            for k in 0..3 {
                jac[k * nv + pre_col + j] = v[k];
                jac[(3 + k) * nv + pre_col + j] = de[k];
                jac[k * nv + base_col + j] -= dt[k];
                jac[(3 + k) * nv + base_col + j] -= de_t[k];
            }
        }
    }
}

/// `½ w |q_pre − q|²`: the pre-grasp (pre-place) configuration stays on
/// the grasp's (place's) IK branch, so the straight approach (descent)
/// between them exists. z = [q | q_pre].
struct PreNear(f64, usize);

impl Cost for PreNear {
    fn num_vars(&self) -> usize {
        2 * self.1
    }
    fn eval(&self, z: &[f64], grad: &mut [f64]) -> f64 {
        let n = z.len() / 2;
        let mut f = 0.0;
        for j in 0..n {
            let d = z[n + j] - z[j];
            f += 0.5 * self.0 * d * d;
            grad[j] = -self.0 * d;
            grad[n + j] = self.0 * d;
        }
        f
    }
}

/// Which parts of the problem to include.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Parts {
    /// Everything: the joint problem.
    Joint,
    /// The grasp cost and the grasp-side constraints only (q_p unused).
    GraspOnly,
}

/// Builds the problem. `fixed` pins variables to values (bounds equal).
pub(crate) fn build(shared: &Arc<Shared>, parts: Parts, fixed: &[(usize, f64)]) -> Result<Problem> {
    let l = shared.layout();
    let n = l.n;
    let nv = l.len();
    let grasp_vars: Vec<usize> = (0..l.grasp_span()).collect();
    let pair_vars: Vec<usize> = (0..l.pair_span()).collect();
    let pre_vars = |place: bool| -> Vec<usize> {
        let base = if place { n + 1 } else { 0 };
        (base..base + n).chain(l.pre_offset(place)..l.pre_offset(place) + n).collect()
    };
    let robot = &shared.robot;
    let o = &shared.opts;
    // Joint limits less a margin, so that the motions in and out of the
    // grasp and the place have room.
    let m = o.joint_margin;
    let (alo, ahi): (Vec<f64>, Vec<f64>) = robot
        .arm()
        .lower()
        .iter()
        .zip(robot.arm().upper())
        .map(|(&l, &h)| if h - l > 4.0 * m { (l + m, h - m) } else { (l, h) })
        .unzip();
    let mut lower = Vec::with_capacity(nv);
    let mut upper = Vec::with_capacity(nv);
    lower.extend_from_slice(&alo);
    upper.extend_from_slice(&ahi);
    lower.push(robot.preshape_limits[0]);
    upper.push(robot.preshape_limits[1]);
    lower.extend_from_slice(&alo);
    upper.extend_from_slice(&ahi);
    for _ in 0..2 {
        lower.extend_from_slice(robot.arm().lower());
        upper.extend_from_slice(robot.arm().upper());
    }
    for &(i, v) in fixed {
        if i >= nv || !v.is_finite() {
            return Err(Error::InvalidInput(format!("cannot fix variable {i} to {v}")));
        }
        let v = v.clamp(lower[i], upper[i]);
        lower[i] = v;
        upper[i] = v;
    }
    let mut p = Problem::new(nv);
    p.set_bounds(&lower, &upper)?;
    let inf = f64::INFINITY;
    let rep = |v: f64, m: usize| vec![v; m];
    let sph = robot.radii().len();
    let every: Vec<usize> = (0..sph).collect();
    let hand: Vec<usize> = (0..sph).filter(|&i| robot.on_hand[i]).collect();
    let spheres =
        |at, against, which: &Vec<usize>| Spheres { shared: shared.clone(), at, against, which: which.clone() };
    let span = |at| if at == At::Grasp { &grasp_vars } else { &pair_vars };

    p.add_cost("grasp", GraspCost(shared.clone()), &grasp_vars)?;
    if o.prior_weight > 0.0 {
        p.add_cost("grasp_prior", GraspPriorCost(shared.clone()), &grasp_vars)?;
    }
    p.add_constraint("grasp_prior", GraspPrior(shared.clone()), &grasp_vars, &[shared.prior_floor], &[inf])?;
    if o.min_grasp_probability > 0.0 {
        let floor = o.min_grasp_probability.min(0.999).ln();
        p.add_constraint("grasp_confidence", GraspConfidence(shared.clone()), &grasp_vars, &[floor], &[inf])?;
    }
    if shared.scene.grasp_sdf.is_some() {
        p.add_constraint(
            "robot_grasp_clearance",
            spheres(At::Grasp, Against::GraspScene, &every),
            span(At::Grasp),
            &rep(o.hand_clearance, sph),
            &rep(inf, sph),
        )?;
    }
    if shared.scene.object_sdf.is_some() && o.hand_object_clearance.is_finite() {
        p.add_constraint(
            "hand_object_clearance",
            spheres(At::Grasp, Against::Object, &hand),
            span(At::Grasp),
            &rep(o.hand_object_clearance, hand.len()),
            &rep(inf, hand.len()),
        )?;
    }
    let (pt, ot) = (o.pre_pose_tolerance[0], o.pre_pose_tolerance[1]);
    let (pre_lo, pre_hi) = ([-pt, -pt, -pt, -ot, -ot, -ot], [pt, pt, pt, ot, ot, ot]);
    p.add_constraint("pregrasp_reachable", PrePose(shared.clone(), false), &pre_vars(false), &pre_lo, &pre_hi)?;
    p.add_cost("pregrasp_near", PreNear(o.pre_near_weight, n), &pre_vars(false))?;
    p.add_constraint(
        "hand_above_pick_surface",
        spheres(At::Grasp, Against::Support, &hand),
        span(At::Grasp),
        &rep(o.table_margin, hand.len()),
        &rep(inf, hand.len()),
    )?;
    p.add_constraint(
        "robot_table_grasp",
        spheres(At::Grasp, Against::Table, &every),
        span(At::Grasp),
        &rep(o.table_margin, sph),
        &rep(inf, sph),
    )?;
    if parts == Parts::GraspOnly {
        return Ok(p);
    }

    p.add_cost("place", PlaceTermCost(shared.clone()), &pair_vars)?;
    let m = shared.scene.object.points.len();
    let t = shared.scene.table;
    let fm = o.footprint_margin;
    let (mut flo, mut fhi) = (Vec::with_capacity(2 * m), Vec::with_capacity(2 * m));
    for _ in 0..m {
        flo.extend([t.min[0] + fm, t.min[1] + fm]);
        fhi.extend([t.max[0] - fm, t.max[1] - fm]);
    }
    p.add_constraint("preplace_reachable", PrePose(shared.clone(), true), &pre_vars(true), &pre_lo, &pre_hi)?;
    p.add_cost("preplace_near", PreNear(o.pre_near_weight, n), &pre_vars(true))?;
    p.add_constraint("footprint", PlacedPoints(shared.clone(), PointKind::Footprint), &pair_vars, &flo, &fhi)?;
    p.add_constraint(
        "above_table",
        PlacedPoints(shared.clone(), PointKind::AboveTable),
        &pair_vars,
        &rep(t.z + o.rest_gap[0], m),
        &rep(inf, m),
    )?;
    if shared.scene.place_sdf.is_some() {
        p.add_constraint(
            "object_clearance",
            PlacedPoints(shared.clone(), PointKind::Clearance),
            &pair_vars,
            &rep(shared.object_clearance(), m),
            &rep(inf, m),
        )?;
        p.add_constraint(
            "robot_place_clearance",
            spheres(At::Place, Against::PlaceScene, &every),
            span(At::Place),
            &rep(o.hand_clearance, sph),
            &rep(inf, sph),
        )?;
    }
    p.add_constraint(
        "robot_table_place",
        spheres(At::Place, Against::Table, &every),
        span(At::Place),
        &rep(o.table_margin, sph),
        &rep(inf, sph),
    )?;
    let u = o.upright_tolerance;
    let any_face = shared.cost.free_orientation();
    let tilt = Tilt { shared: shared.clone(), any_face };
    p.add_constraint(if any_face { "on_a_face" } else { "upright" }, tilt, &pair_vars, &[-u, -u], &[u, u])?;
    if !any_face {
        let obj = &shared.scene.object;
        let base = t.z + (obj.frame.pose.translation.z - obj.support_z);
        p.add_constraint(
            "rest_height",
            RestHeight(shared.clone()),
            &pair_vars,
            &[base + o.rest_gap[0]],
            &[base + o.rest_gap[1]],
        )?;
    }
    let _ = n;
    Ok(p)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::planner::Task;
    use crate::planner::scene::{Scene, SceneOptions, Table};
    use crate::sdf::Gradient;
    use rand::{RngExt, SeedableRng};

    /// A box's visible faces (x < cx side and top), as a camera would see it.
    fn box_cloud(c: [f64; 3], h: [f64; 3]) -> Vec<Point3<f64>> {
        let mut v = Vec::new();
        let n = 12;
        for i in 0..=n {
            for j in 0..=n {
                let (a, b) = (i as f64 / n as f64 * 2.0 - 1.0, j as f64 / n as f64 * 2.0 - 1.0);
                v.push(Point3::new(c[0] - h[0], c[1] + a * h[1], c[2] + (b + 1.0) * h[2]));
                v.push(Point3::new(c[0] + a * h[0], c[1] + b * h[1], c[2] + 2.0 * h[2]));
                v.push(Point3::new(c[0] + a * h[0], c[1] - h[1], c[2] + (b + 1.0) * h[2]));
            }
        }
        v
    }

    pub(crate) fn shared(task: &Task) -> Arc<Shared> {
        shared_with(task, super::super::PlannerOptions::default())
    }

    fn shared_with(task: &Task, opts: super::super::PlannerOptions) -> Arc<Shared> {
        let scene = Scene {
            grasp: Some(box_cloud([0.58, -0.45, 0.0], [0.03, 0.03, 0.05])),
            ..Scene::new(
                box_cloud([0.5, -0.4, 0.0], [0.02, 0.045, 0.0875]),
                [box_cloud([0.45, 0.4, 0.0], [0.04, 0.04, 0.06]), box_cloud([0.62, 0.25, 0.0], [0.03, 0.05, 0.1])]
                    .concat(),
                Table { min: [0.25, 0.1], max: [0.75, 0.6], z: 0.0 },
            )
        };
        let scene = SceneModel::build(&scene, &opts.scene).unwrap();
        let model = Arc::new(GraspModel::bundled().unwrap());
        let encoding = model.encode(&scene.object.voxels).unwrap();
        let mixture = model.prior(&encoding).unwrap();
        let cost = task.cost(&scene);
        Arc::new(Shared {
            id: next_id(),
            robot: HandArm::bundled(Isometry3::identity()).unwrap(),
            scene,
            model,
            encoding,
            mixture,
            prior_floor: -50.0,
            cost,
            opts,
        })
    }

    /// Central differences of every cost and constraint row, with the SDFs
    /// read with the given gradient. With [`Gradient::Slope`] (the
    /// derivative of the interpolated distance) every row is held to 1e-5,
    /// bar the clearance entries whose difference quotient straddles a voxel
    /// face. With [`Gradient::Blended`], the planner's default, the
    /// clearance rows are held statistically: that gradient is not the
    /// derivative of the interpolation.
    fn check_gradients(task: &Task, gradient: Gradient) {
        // Without the f32 network term (checked on its own above).
        let scene = SceneOptions { sdf_gradient: gradient, ..Default::default() };
        let sh = shared_with(task, super::super::PlannerOptions { grasp_weight: 0.0, scene, ..Default::default() });
        let p = build(&sh, Parts::Joint, &[]).unwrap();
        let n = p.num_vars();
        let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(3);
        let (lo, hi) = (p.lower().to_vec(), p.upper().to_vec());
        let rows = p.num_constraint_rows();
        // Three random configurations, and three where some clearance row
        // is inside its SDF's band (a slope), where random ones seldom are:
        // most put the hand and the object far from everything.
        let draw = |rng: &mut rand::rngs::Xoshiro256PlusPlus| -> Vec<f64> {
            (0..n).map(|i| rng.random_range(lo[i] * 0.5..hi[i] * 0.5)).collect()
        };
        // (Judged by the values alone, not by the Jacobian under test: a
        // clearance that moves when every variable moves a little.)
        let sloped = |z: &[f64]| {
            let (mut v, mut w, mut jac) = (vec![0.0; rows], vec![0.0; rows], faer::Mat::zeros(rows, n));
            let moved: Vec<f64> = z.iter().map(|x| x + 1e-4).collect();
            p.eval_constraints(z, &mut v, &mut jac).unwrap();
            p.eval_constraints(&moved, &mut w, &mut jac).unwrap();
            (0..rows).any(|r| p.row_name(r).unwrap().0.contains("clearance") && (w[r] - v[r]).abs() > 1e-7)
        };
        let mut configs: Vec<Vec<f64>> = (0..3).map(|_| draw(&mut rng)).collect();
        let near: Vec<Vec<f64>> = (0..2000).map(|_| draw(&mut rng)).filter(|z| sloped(z)).take(3).collect();
        assert_eq!(near.len(), 3, "{task:?}: too few configurations with a clearance in its band");
        configs.extend(near);
        let (mut rels, mut held, mut straddled) = (Vec::new(), 0, 0);
        for (trial, z) in configs.into_iter().enumerate() {
            let mut g = vec![0.0; n];
            p.eval_cost(&z, &mut g).unwrap();
            let mut v = vec![0.0; rows];
            let mut jac = faer::Mat::zeros(rows, n);
            p.eval_constraints(&z, &mut v, &mut jac).unwrap();
            let h = 1e-6;
            let (mut va, mut vb, mut sink) = (vec![0.0; rows], vec![0.0; rows], faer::Mat::zeros(rows, n));
            for i in 0..n {
                let (mut a, mut b) = (z.clone(), z.clone());
                a[i] += h;
                b[i] -= h;
                let mut gs = vec![0.0; n];
                let fd = (p.eval_cost(&a, &mut gs).unwrap() - p.eval_cost(&b, &mut gs).unwrap()) / (2.0 * h);
                assert!(
                    (fd - g[i]).abs() < 1e-5 * (1.0 + fd.abs()),
                    "{task:?} trial {trial} cost d/dz{i}: fd {fd} vs {}",
                    g[i]
                );
                p.eval_constraints(&a, &mut va, &mut sink).unwrap();
                p.eval_constraints(&b, &mut vb, &mut sink).unwrap();
                for r in 0..rows {
                    let fd = (va[r] - vb[r]) / (2.0 * h);
                    let an = jac[(r, i)];
                    let (name, k) = p.row_name(r).unwrap();
                    let tol = 1e-5 * (1.0 + fd.abs());
                    // A clearance reads a voxel field: where a voxel face is
                    // crossed inside ±h the one-sided slopes disagree and the
                    // difference quotient means nothing.
                    let sdf = name.contains("clearance");
                    if sdf {
                        let (right, left) = ((va[r] - v[r]) / h, (v[r] - vb[r]) / h);
                        if (right - left).abs() > 1e-3 * (1.0 + fd.abs()) {
                            straddled += 1;
                            continue;
                        }
                        if gradient == Gradient::Blended {
                            // (Where the distance is clamped flat at the
                            // truncation, the blended gradient need not be 0.)
                            if right == 0.0 && left == 0.0 {
                                continue;
                            }
                            // Its Jacobian uses the field's interpolated
                            // gradient, which differs from the derivative of
                            // the interpolated distance by O(voxel / radius of
                            // curvature) (jpp-sdf's tests). (Either side
                            // non-zero: a term the Jacobian lacks shows as an
                            // entry it leaves at 0.)
                            let scale = an.abs().max(fd.abs());
                            if scale > 1e-3 {
                                rels.push((fd - an).abs() / scale);
                            }
                            continue;
                        }
                        held += usize::from(fd.abs() > 1e-3);
                    }
                    assert!((fd - an).abs() <= tol, "{task:?} trial {trial} {name}[{k}] d/dz{i}: fd {fd} vs {an}");
                }
            }
        }
        if gradient == Gradient::Slope {
            // Enough sloped clearance entries held one by one, and few skipped.
            println!("{task:?}: {held} sloped clearance entries held to 1e-5, {straddled} straddling a face");
            assert!(held >= 30 && straddled * 20 < held, "{task:?}: {held} held, {straddled} straddled");
            return;
        }
        // A clearance row's Jacobian is the point's (as the footprint and
        // above-table rows', held to 1e-5 above) times the field's gradient
        // (held to the field in jpp-sdf's tests). Near a box's edges and the
        // truncation shell that gradient and the slope of the distance
        // differ wholly, so entries are not held one by one; most must agree
        // to a few per cent, which a wrong sign or a missing chain-rule term
        // would not.
        rels.sort_by(f64::total_cmp);
        let n = rels.len();
        assert!(n >= 30, "{task:?}: only {n} clearance Jacobian entries with a slope");
        let (median, beyond) = (rels[n / 2], rels.iter().filter(|&&r| r > 0.15).count());
        println!("{task:?}: {n} clearance entries, median relative error {median:.3}, {beyond} beyond 15 %");
        assert!(median < 0.06 && beyond * 10 < n * 3, "{task:?}: median {median:.3}, {beyond} of {n} beyond 15 %");
    }

    #[test]
    fn each_cost_gradient_matches_central_differences() {
        let sh = shared(&Task::Target { position: Point3::new(0.5, 0.3, 0.09), yaw: 0.3, yaw_weight: 0.05 });
        let l = sh.layout();
        let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(5);
        let q: Vec<f64> = (0..l.pair_span()).map(|_| rng.random_range(-0.8..0.8)).collect();
        let costs: Vec<(&str, Box<dyn Cost>)> = vec![
            ("grasp", Box::new(GraspCost(sh.clone()))),
            ("prior", Box::new(GraspPriorCost(sh.clone()))),
            ("place", Box::new(PlaceTermCost(sh.clone()))),
        ];
        for (name, c) in costs {
            let m = c.num_vars();
            let x = &q[..m];
            let mut g = vec![0.0; m];
            c.eval(x, &mut g);
            // The grasp network computes in f32: a larger step, a looser check
            // (its own gradient is checked in tests/grasp_model.rs; the chain
            // rule through FK is the prior's, checked tightly here).
            let (h, rel, abs) = if name == "grasp" { (1e-3, 0.05, 0.05) } else { (1e-6, 1e-6, 1e-6) };
            for i in 0..m {
                let (mut a, mut b) = (x.to_vec(), x.to_vec());
                a[i] += h;
                b[i] -= h;
                let mut s = vec![0.0; m];
                let fd = (c.eval(&a, &mut s) - c.eval(&b, &mut s)) / (2.0 * h);
                assert!(
                    (fd - g[i]).abs() <= rel * fd.abs().max(g[i].abs()) + abs,
                    "{name} d/dz{i}: fd {fd} vs {}",
                    g[i]
                );
            }
        }
    }

    /// The open hand may not push into the object: the rows are negative
    /// with the palm at the object's centre, and positive with it 30 cm above.
    #[test]
    fn hand_object_clearance_sees_the_object() {
        let sh = shared(&Task::Pack);
        let p = build(&sh, Parts::Joint, &[]).unwrap();
        let rows = p.num_constraint_rows();
        let worst_at = |palm: Isometry3<f64>| {
            let q = sh.robot.ik(&palm, &sh.robot.home, 8, 1).unwrap();
            let mut z = vec![0.0; p.num_vars()];
            let n = q.len();
            z[..n].copy_from_slice(&q);
            z[n] = 0.0;
            let (mut v, mut jac) = (vec![0.0; rows], faer::Mat::zeros(rows, p.num_vars()));
            p.eval_constraints(&z, &mut v, &mut jac).unwrap();
            (0..rows)
                .filter(|&r| p.row_name(r).unwrap().0 == "hand_object_clearance")
                .map(|r| v[r])
                .fold(f64::INFINITY, f64::min)
        };
        // Palm x pointing down (a top grasp), at the box's centre and above it.
        let down = nalgebra::UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
        let inside = worst_at(Isometry3::from_parts(nalgebra::Translation3::new(0.5, -0.4, 0.09), down));
        let above = worst_at(Isometry3::from_parts(nalgebra::Translation3::new(0.5, -0.4, 0.5), down));
        assert!(inside < -0.01, "palm inside the object: {inside}");
        assert!(above > 0.0, "palm 30 cm above it: {above}");
    }

    /// Stacking rests the object on the place scene, so its points keep the
    /// stack clearance from the place SDF; every other task the wider one.
    #[test]
    fn a_stacked_object_keeps_the_stack_clearance_and_others_the_object_clearance() {
        let lower_bounds = |task: &Task| {
            let sh = shared(task);
            let p = build(&sh, Parts::Joint, &[]).unwrap();
            let (lo, _) = p.constraint_bounds();
            let v: Vec<f64> =
                (0..lo.len()).filter(|&r| p.row_name(r).unwrap().0 == "object_clearance").map(|r| lo[r]).collect();
            assert!(!v.is_empty(), "{task:?} has no object_clearance rows");
            (v, sh.opts.clone())
        };
        let (v, o) = lower_bounds(&Task::Pack);
        assert!(o.object_clearance != o.stack_clearance);
        assert!(v.iter().all(|&b| b == o.object_clearance), "{v:?}");
        let (v, o) = lower_bounds(&Task::Stack { xy: [0.45, 0.4] });
        assert!(v.iter().all(|&b| b == o.stack_clearance), "{v:?}");
    }

    /// Stacking pulls the object over the top face of what stands near the
    /// task's point, not over the point: a block set down off it carries
    /// the stack with it.
    #[test]
    fn stacking_centres_on_the_top_face_of_what_stands_there() {
        let sh = shared(&Task::Pack);
        // The place scene's 8 × 8 × 12 cm box centred at (0.45, 0.40).
        let s = crate::planner::StackCost::new(&sh.scene, [0.47, 0.42]);
        assert!((s.top() - 0.12).abs() < 0.006, "top {}", s.top());
        let [x, y] = s.centre();
        assert!((x - 0.45).hypot(y - 0.40) < 0.006, "centred at ({x:.3}, {y:.3})");
        // Nothing within 6 cm: the table, at the point itself.
        let s = crate::planner::StackCost::new(&sh.scene, [0.3, 0.5]);
        assert_eq!((s.top(), s.centre()), (0.0, [0.3, 0.5]));
        // A taller box 1 cm beside it, more than 6 cm from the point: its
        // top does not join the face (that would move the centre 4 cm).
        // The rows of its seen sides at the face's height, 1 cm from the
        // face's edge, do, and move it a few millimetres.
        let mut scene = sh.scene.clone();
        scene.clutter.extend(box_cloud([0.54, 0.40, 0.0], [0.04, 0.04, 0.1]));
        let s = crate::planner::StackCost::new(&scene, [0.43, 0.40]);
        assert!((s.top() - 0.12).abs() < 0.006, "top {}", s.top());
        let [x, y] = s.centre();
        assert!((x - 0.45).hypot(y - 0.40) < 0.01, "centred at ({x:.3}, {y:.3}) with a taller neighbour");
    }

    /// The face constraint's two values are the sine of the tilt from the
    /// nearest face (an independent measure: the angle between world z and
    /// the frame axis nearest it), whichever face that is.
    #[test]
    fn the_face_rows_measure_the_tilt_from_the_nearest_face() {
        let sh = shared(&Task::Stack { xy: [0.45, 0.4] });
        let p = build(&sh, Parts::Joint, &[]).unwrap();
        let n = p.num_vars();
        let rows = p.num_constraint_rows();
        let face: Vec<usize> = (0..rows).filter(|&r| p.row_name(r).unwrap().0 == "on_a_face").collect();
        assert_eq!(face.len(), 2);
        assert!((0..rows).all(|r| p.row_name(r).unwrap().0 != "upright"));
        let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(5);
        let (lo, hi) = (p.lower().to_vec(), p.upper().to_vec());
        let mut faces = std::collections::BTreeSet::new();
        for _ in 0..40 {
            let z: Vec<f64> = (0..n).map(|i| rng.random_range(lo[i]..hi[i])).collect();
            let (mut v, mut jac) = (vec![0.0; rows], faer::Mat::zeros(rows, n));
            p.eval_constraints(&z, &mut v, &mut jac).unwrap();
            let k = sh.kin(&z).unwrap();
            let axes = [Vector3::x(), Vector3::y(), Vector3::z()].map(|a| (k.pose.rotation * a).z.abs());
            let (j, c) = axes.iter().enumerate().fold((0, 0.0), |b, (j, &c)| if c > b.1 { (j, c) } else { b });
            faces.insert(j);
            let sine = c.min(1.0).acos().sin();
            assert!((v[face[0]].hypot(v[face[1]]) - sine).abs() < 1e-9, "{:?} vs {sine}", (v[face[0]], v[face[1]]));
        }
        assert!(faces.len() > 1, "random configurations all rested on the same face: {faces:?}");
    }

    #[test]
    fn gradients_of_every_term_match_central_differences() {
        let tasks = [
            Task::Target { position: Point3::new(0.5, 0.3, 0.09), yaw: 0.3, yaw_weight: 0.05 },
            Task::Pack,
            Task::Stack { xy: [0.45, 0.4] },
            Task::Inline { point: [0.4, 0.2], angle: 0.5 },
        ];
        for task in &tasks {
            check_gradients(task, Gradient::Blended);
        }
    }

    #[test]
    fn with_the_sdfs_slope_every_jacobian_entry_matches_central_differences() {
        // The clearance rows' chain rule (sphere Jacobian × field gradient)
        // held entry by entry, where the field's gradient is exact.
        // (The rows do not depend on the task.)
        check_gradients(
            &Task::Target { position: Point3::new(0.5, 0.3, 0.09), yaw: 0.3, yaw_weight: 0.05 },
            Gradient::Slope,
        );
    }
}
