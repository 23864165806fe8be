//! Placement costs H(X_WO) of the paper (Sec. IV-A, Eq. 6–9) and the trait
//! for your own. The likelihood of a placement is G = exp(−α H).
//!
//! A cost sees the object's pose at the place and its collision points
//! there, and returns H with its gradient as a [`PoseGradient`]: for a
//! small rigid motion of the object that moves its origin by `dc` and
//! rotates it by the world-frame angle vector `ω`, `dH = force·dc + torque·ω`.
//! A cost that depends on points `x_i` with `∂H/∂x_i = g_i` adds
//! `g_i` to `force` and `(x_i − c) × g_i` to `torque`
//! ([`PoseGradient::add_point`]).

use std::sync::Arc;

use nalgebra::{Isometry3, Point3, Vector3};

use super::scene::SceneModel;
use crate::{Error, Result};

/// Gradient of a placement cost w.r.t. a rigid motion of the object (see the module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PoseGradient {
    /// `∂H/∂c`, the object origin's displacement.
    pub force: Vector3<f64>,
    /// `∂H/∂ω`, the object's rotation (world frame, about its origin).
    pub torque: Vector3<f64>,
}

impl PoseGradient {
    /// Adds the effect of `∂H/∂x = g` at the point `x` of an object whose origin is `c`.
    pub fn add_point(&mut self, c: &Point3<f64>, x: &Point3<f64>, g: &Vector3<f64>) {
        self.force += g;
        self.torque += (x - c).cross(g);
    }
}

/// A placement cost. Implement it for your own task and pass it as
/// [`Task::Custom`].
pub trait PlaceCost: Send + Sync {
    /// Name, used in plans and errors.
    fn name(&self) -> &str;
    /// α of G = exp(−α H).
    fn alpha(&self) -> f64;
    /// Whether the object may turn freely (SE(3)), onto any face of its
    /// frame's box (the planner's `on_a_face` rows keep it resting on one,
    /// within `PlannerOptions::upright_tolerance`); otherwise it stays
    /// upright (SE(2)).
    fn free_orientation(&self) -> bool {
        false
    }
    /// Whether the object is meant to rest on the place scene (stacking)
    /// rather than on the table beside it: its points then keep
    /// `PlannerOptions::stack_clearance` from the place SDF, not the wider
    /// `object_clearance`, so that it can sit on what it is stacked on.
    fn rests_on_the_scene(&self) -> bool {
        false
    }
    /// H at object pose `pose` with its collision points `points` there
    /// (world); writes the gradient into `grad` (zeroed by the caller).
    fn eval(&self, pose: &Isometry3<f64>, points: &[Point3<f64>], grad: &mut PoseGradient) -> f64;
}

/// What to do with the object: one of the paper's tasks or your own cost.
#[derive(Clone)]
pub enum Task {
    /// Eq. 6: go to a target position and yaw.
    Target {
        /// Target of the object's origin (its cloud's centroid), world.
        position: Point3<f64>,
        /// Target yaw of its principal axis (radians; axis direction, so modulo π).
        yaw: f64,
        /// Weight of the yaw term (m² per unit of sin²Δyaw).
        yaw_weight: f64,
    },
    /// Eq. 7: keep the bounding box of all objects on the table small.
    Pack,
    /// Eq. 8: stack on whatever stands at (x, y), centred on its top face,
    /// as low as possible; the orientation is free, but the object rests on
    /// a face of its frame's box (`PlannerOptions::upright_tolerance`).
    Stack {
        /// Centre of the stack (world).
        xy: [f64; 2],
    },
    /// Eq. 9: onto the line through `point` at `angle`.
    Inline {
        /// A point of the line (world).
        point: [f64; 2],
        /// Its direction (radians from +x).
        angle: f64,
    },
    /// A user's cost.
    Custom(Arc<dyn PlaceCost>),
}

impl std::fmt::Debug for Task {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Task::Target { position, yaw, .. } => write!(f, "Target({:?}, yaw {yaw})", position.coords.as_slice()),
            Task::Pack => write!(f, "Pack"),
            Task::Stack { xy } => write!(f, "Stack({xy:?})"),
            Task::Inline { point, angle } => write!(f, "Inline({point:?}, {angle})"),
            Task::Custom(c) => write!(f, "Custom({})", c.name()),
        }
    }
}

impl Task {
    /// Checks the task's numbers: finite, a yaw weight ≥ 0, a user cost's
    /// α finite and ≥ 0 (a negative α would maximise its H). A NaN here
    /// would make every start's objective NaN and the plan "infeasible".
    pub fn validate(&self) -> Result<()> {
        let finite = |name: &str, v: &[f64]| {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(Error::InvalidInput(format!("task {name} must be finite, got {v:?}")))
            }
        };
        match self {
            Task::Target { position, yaw, yaw_weight } => {
                finite("target position", position.coords.as_slice())?;
                finite("target yaw", &[*yaw])?;
                if !(yaw_weight.is_finite() && *yaw_weight >= 0.0) {
                    return Err(Error::InvalidInput(format!("task target yaw_weight must be ≥ 0, got {yaw_weight}")));
                }
                Ok(())
            }
            Task::Pack => Ok(()),
            Task::Stack { xy } => finite("stack xy", xy),
            Task::Inline { point, angle } => finite("inline line", &[point[0], point[1], *angle]),
            Task::Custom(c) => {
                let a = c.alpha();
                if a.is_finite() && a >= 0.0 {
                    Ok(())
                } else {
                    Err(Error::InvalidInput(format!("cost '{}': alpha must be finite and ≥ 0, got {a}", c.name())))
                }
            }
        }
    }

    /// The cost of this task in `scene`.
    pub fn cost(&self, scene: &SceneModel) -> Arc<dyn PlaceCost> {
        match self {
            Task::Target { position, yaw, yaw_weight } => {
                Arc::new(TargetCost { position: *position, yaw: *yaw, yaw_weight: *yaw_weight, alpha: 100.0 })
            }
            Task::Pack => Arc::new(PackCost::new(scene, 20.0)),
            Task::Stack { xy } => Arc::new(StackCost::new(scene, *xy)),
            Task::Inline { point, angle } => Arc::new(InlineCost { point: *point, angle: *angle, alpha: 100.0 }),
            Task::Custom(c) => c.clone(),
        }
    }
}

/// Yaw of the pose's x axis and its gradient w.r.t. ω.
fn yaw_and_gradient(pose: &Isometry3<f64>) -> (f64, Vector3<f64>) {
    let e = pose.rotation * Vector3::x();
    let h2 = (e.x * e.x + e.y * e.y).max(1e-12);
    (e.y.atan2(e.x), Vector3::new(-e.x * e.z / h2, -e.y * e.z / h2, 1.0))
}

/// Eq. 6: H = ½|c − c_t|² + ½ w sin²(ψ − ψ_t).
#[derive(Clone, Debug)]
pub struct TargetCost {
    /// Target position.
    pub position: Point3<f64>,
    /// Target yaw.
    pub yaw: f64,
    /// Yaw weight.
    pub yaw_weight: f64,
    /// α.
    pub alpha: f64,
}

impl PlaceCost for TargetCost {
    fn name(&self) -> &str {
        "target"
    }
    fn alpha(&self) -> f64 {
        self.alpha
    }
    fn eval(&self, pose: &Isometry3<f64>, _points: &[Point3<f64>], grad: &mut PoseGradient) -> f64 {
        let d = pose.translation.vector - self.position.coords;
        let (psi, dpsi) = yaw_and_gradient(pose);
        let delta = psi - self.yaw;
        grad.force += d;
        grad.torque += dpsi * (0.5 * self.yaw_weight * (2.0 * delta).sin());
        0.5 * d.norm_squared() + 0.5 * self.yaw_weight * delta.sin().powi(2)
    }
}

/// Eq. 7: H = area of the x–y bounding box of the clutter and the placed
/// object (with the table's nearest corner to the robot as the reference
/// point when the table is empty).
#[derive(Clone, Debug)]
pub struct PackCost {
    lo: [f64; 2],
    hi: [f64; 2],
    /// α.
    pub alpha: f64,
}

impl PackCost {
    /// The packing cost around `scene`'s clutter.
    pub fn new(scene: &SceneModel, alpha: f64) -> Self {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        let t = &scene.table;
        let mut pts: Vec<[f64; 2]> = scene
            .clutter
            .iter()
            .filter(|p| p.x >= t.min[0] && p.x <= t.max[0] && p.y >= t.min[1] && p.y <= t.max[1])
            .map(|p| [p.x, p.y])
            .collect();
        if pts.is_empty() {
            pts.push(t.min);
        }
        for p in &pts {
            for k in 0..2 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        Self { lo, hi, alpha }
    }
}

impl PlaceCost for PackCost {
    fn name(&self) -> &str {
        "pack"
    }
    fn alpha(&self) -> f64 {
        self.alpha
    }
    fn eval(&self, pose: &Isometry3<f64>, points: &[Point3<f64>], grad: &mut PoseGradient) -> f64 {
        let c = Point3::from(pose.translation.vector);
        // Per axis: the extent, and which placed point (if any) sets each side.
        let mut ext = [0.0; 2];
        let mut sides: [[Option<usize>; 2]; 2] = [[None; 2]; 2];
        for k in 0..2 {
            let (mut lo, mut hi) = (self.lo[k], self.hi[k]);
            for (i, p) in points.iter().enumerate() {
                if p[k] < lo {
                    lo = p[k];
                    sides[k][0] = Some(i);
                }
                if p[k] > hi {
                    hi = p[k];
                    sides[k][1] = Some(i);
                }
            }
            ext[k] = (hi - lo).max(0.0);
        }
        for k in 0..2 {
            let other = ext[1 - k];
            for (side, sign) in [(0, -1.0), (1, 1.0)] {
                if let Some(i) = sides[k][side] {
                    let mut g = Vector3::zeros();
                    g[k] = sign * other;
                    grad.add_point(&c, &points[i], &g);
                }
            }
        }
        ext[0] * ext[1]
    }
}

/// Eq. 8, with the stack's position: H = h(R) + ½ k |c_xy − s|² + ½ k (z_min − top)²
/// where h(R) = Σ_j |R_zj| e_j is the height of the object's box, c the
/// mean of its collision points (its origin when given none) and s the
/// centre of the stack's top face.
#[derive(Clone, Debug)]
pub struct StackCost {
    /// Where the object's centre is pulled: the centre of the top face of
    /// what stands there (the task's xy if nothing does).
    xy: [f64; 2],
    top: f64,
    extent: Vector3<f64>,
    /// Stiffness of the position terms (1/m).
    pub stiffness: f64,
    /// α.
    pub alpha: f64,
}

impl StackCost {
    /// Stacking on whatever stands within 6 cm of `xy` in `scene` (the
    /// table if nothing), centred on its top face: the place-scene points
    /// within 5 mm of its top height that join, 1.5 cm apart at most, onto
    /// those within the 6 cm. A block set down off `xy` carries the stack
    /// with it.
    pub fn new(scene: &SceneModel, xy: [f64; 2]) -> Self {
        let near = |p: &Point3<f64>| (p.x - xy[0]).hypot(p.y - xy[1]) < 0.06;
        let top = scene.clutter.iter().filter(|p| near(p)).map(|p| p.z).fold(scene.table.z, f64::max);
        const LINK: f64 = 0.015;
        let band: Vec<&Point3<f64>> = scene.clutter.iter().filter(|p| (p.z - top).abs() < 0.005).collect();
        // Grow the top face from its points near `xy`, looking for
        // neighbours in the 3 × 3 cells of a LINK-sized grid around each.
        let cell = |p: &Point3<f64>| ((p.x / LINK).floor() as i64, (p.y / LINK).floor() as i64);
        let mut grid: std::collections::HashMap<(i64, i64), Vec<usize>> = std::collections::HashMap::new();
        for (i, p) in band.iter().enumerate() {
            grid.entry(cell(p)).or_default().push(i);
        }
        let mut joined: Vec<bool> = band.iter().map(|p| near(p)).collect();
        let mut stack: Vec<usize> = (0..band.len()).filter(|&i| joined[i]).collect();
        while let Some(i) = stack.pop() {
            let (cx, cy) = cell(band[i]);
            for key in (cx - 1..=cx + 1).flat_map(|x| (cy - 1..=cy + 1).map(move |y| (x, y))) {
                for &j in grid.get(&key).map_or(&[][..], |v| v.as_slice()) {
                    if !joined[j] && (band[i].xy() - band[j].xy()).norm() < LINK {
                        joined[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        let face: Vec<&Point3<f64>> = band.iter().zip(&joined).filter(|(_, j)| **j).map(|(p, _)| *p).collect();
        let centre = match face.len() {
            0 => xy,
            n => {
                let s = face.iter().fold([0.0, 0.0], |a, p| [a[0] + p.x, a[1] + p.y]);
                [s[0] / n as f64, s[1] / n as f64]
            }
        };
        Self { xy: centre, top, extent: scene.object.frame.extent, stiffness: 100.0, alpha: 10.0 }
    }

    /// Where the object's centre is pulled (world x, y).
    pub fn centre(&self) -> [f64; 2] {
        self.xy
    }

    /// Height of the top of the stack (world).
    pub fn top(&self) -> f64 {
        self.top
    }
}

impl PlaceCost for StackCost {
    fn name(&self) -> &str {
        "stack"
    }
    fn alpha(&self) -> f64 {
        self.alpha
    }
    fn free_orientation(&self) -> bool {
        true
    }
    fn rests_on_the_scene(&self) -> bool {
        true
    }
    fn eval(&self, pose: &Isometry3<f64>, points: &[Point3<f64>], grad: &mut PoseGradient) -> f64 {
        let r = pose.rotation.to_rotation_matrix();
        let r = r.matrix();
        let mut h = 0.0;
        for j in 0..3 {
            let s = r[(2, j)].signum();
            h += r[(2, j)].abs() * self.extent[j];
            // d R_zj = ω_x R_yj − ω_y R_xj
            grad.torque.x += s * self.extent[j] * r[(1, j)];
            grad.torque.y -= s * self.extent[j] * r[(0, j)];
        }
        let c = Point3::from(pose.translation.vector);
        // The centre pulled over the stack: the mean of the collision
        // points (the frame's origin is the seen cloud's centroid, biased
        // towards the camera), or the origin without points.
        let (dx, dy) = if points.is_empty() {
            let (dx, dy) = (c.x - self.xy[0], c.y - self.xy[1]);
            grad.force += Vector3::new(dx, dy, 0.0) * self.stiffness;
            (dx, dy)
        } else {
            let n = points.len() as f64;
            let m = points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
            let (dx, dy) = (m.x - self.xy[0], m.y - self.xy[1]);
            let g = Vector3::new(dx, dy, 0.0) * (self.stiffness / n);
            for p in points {
                grad.add_point(&c, p, &g);
            }
            (dx, dy)
        };
        let mut value = h + 0.5 * self.stiffness * (dx * dx + dy * dy);
        if let Some((i, low)) = points.iter().enumerate().min_by(|a, b| a.1.z.total_cmp(&b.1.z)) {
            let dz = low.z - self.top;
            grad.add_point(&c, &points[i], &Vector3::new(0.0, 0.0, self.stiffness * dz));
            value += 0.5 * self.stiffness * dz * dz;
        }
        value
    }
}

/// Eq. 9: H = ((c − p)·n)², n the line's normal.
#[derive(Clone, Debug)]
pub struct InlineCost {
    /// A point of the line.
    pub point: [f64; 2],
    /// Its direction.
    pub angle: f64,
    /// α.
    pub alpha: f64,
}

impl PlaceCost for InlineCost {
    fn name(&self) -> &str {
        "inline"
    }
    fn alpha(&self) -> f64 {
        self.alpha
    }
    fn eval(&self, pose: &Isometry3<f64>, _points: &[Point3<f64>], grad: &mut PoseGradient) -> f64 {
        let n = Vector3::new(-self.angle.sin(), self.angle.cos(), 0.0);
        let c = pose.translation.vector;
        let d = (c.x - self.point[0]) * n.x + (c.y - self.point[1]) * n.y;
        grad.force += n * (2.0 * d);
        d * d
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    /// Checks a cost's gradient against central differences of rigid motions.
    fn check(cost: &dyn PlaceCost, pose: Isometry3<f64>, local: &[Point3<f64>]) {
        let eval = |x: &Isometry3<f64>, g: &mut PoseGradient| {
            let pts: Vec<Point3<f64>> = local.iter().map(|p| x * p).collect();
            cost.eval(x, &pts, g)
        };
        let mut g = PoseGradient::default();
        eval(&pose, &mut g);
        let h = 1e-6;
        for k in 0..6 {
            let mut d = Vector3::zeros();
            d[k % 3] = h;
            let moved = |sign: f64| {
                if k < 3 {
                    Isometry3::from_parts(Translation3::from(pose.translation.vector + d * sign), pose.rotation)
                } else {
                    let r = UnitQuaternion::from_scaled_axis(d * sign);
                    Isometry3::from_parts(pose.translation, r * pose.rotation)
                }
            };
            let mut sink = PoseGradient::default();
            let fd = (eval(&moved(1.0), &mut sink) - eval(&moved(-1.0), &mut sink)) / (2.0 * h);
            let an = if k < 3 { g.force[k] } else { g.torque[k - 3] };
            assert!((fd - an).abs() < 1e-5 * (1.0 + an.abs()), "{}: component {k}: fd {fd} vs {an}", cost.name());
        }
    }

    fn pose() -> Isometry3<f64> {
        Isometry3::from_parts(Translation3::new(0.42, 0.31, 0.07), UnitQuaternion::from_euler_angles(0.2, -0.3, 0.7))
    }

    fn local() -> Vec<Point3<f64>> {
        vec![
            Point3::new(0.05, 0.01, -0.06),
            Point3::new(-0.04, 0.03, 0.05),
            Point3::new(0.01, -0.05, 0.02),
            Point3::new(0.02, 0.04, -0.07),
        ]
    }

    #[test]
    fn gradients_match_central_differences() {
        check(
            &TargetCost { position: Point3::new(0.5, 0.2, 0.06), yaw: 0.4, yaw_weight: 0.3, alpha: 1.0 },
            pose(),
            &local(),
        );
        check(&InlineCost { point: [0.3, 0.1], angle: 0.6, alpha: 1.0 }, pose(), &local());
        let pack = PackCost { lo: [0.45, 0.2], hi: [0.6, 0.32], alpha: 1.0 };
        check(&pack, pose(), &local());
        let stack = StackCost {
            xy: [0.4, 0.3],
            top: 0.05,
            extent: Vector3::new(0.08, 0.05, 0.12),
            stiffness: 100.0,
            alpha: 1.0,
        };
        check(&stack, pose(), &local());
    }

    #[test]
    fn costs_have_their_minimum_where_the_task_says() {
        let up = |x: f64, y: f64, yaw: f64| {
            Isometry3::from_parts(Translation3::new(x, y, 0.05), UnitQuaternion::from_euler_angles(0.0, 0.0, yaw))
        };
        let mut g = PoseGradient::default();
        let t = TargetCost { position: Point3::new(0.5, 0.2, 0.05), yaw: 0.3, yaw_weight: 0.1, alpha: 1.0 };
        assert!(t.eval(&up(0.5, 0.2, 0.3), &[], &mut g).abs() < 1e-12);
        assert!(t.eval(&up(0.5, 0.2, 0.3 + std::f64::consts::PI), &[], &mut g).abs() < 1e-12);
        assert!(t.eval(&up(0.6, 0.2, 0.3), &[], &mut g) > 0.004);
        let l = InlineCost { point: [0.0, 0.0], angle: std::f64::consts::FRAC_PI_4, alpha: 1.0 };
        assert!(l.eval(&up(0.3, 0.3, 0.0), &[], &mut g).abs() < 1e-12);
        assert!((l.eval(&up(0.3, 0.1, 0.0), &[], &mut g) - 0.02).abs() < 1e-12);
        // Packing: a point inside the clutter box costs its area; outside grows it.
        let p = PackCost { lo: [0.0, 0.0], hi: [0.2, 0.1], alpha: 1.0 };
        assert!((p.eval(&up(0.1, 0.05, 0.0), &[Point3::new(0.1, 0.05, 0.0)], &mut g) - 0.02).abs() < 1e-12);
        assert!((p.eval(&up(0.3, 0.05, 0.0), &[Point3::new(0.3, 0.05, 0.0)], &mut g) - 0.03).abs() < 1e-12);
        // Stacking: a box lying down is lower than standing.
        let s =
            StackCost { xy: [0.0, 0.0], top: 0.0, extent: Vector3::new(0.05, 0.05, 0.2), stiffness: 100.0, alpha: 1.0 };
        let standing = Isometry3::identity();
        let lying = Isometry3::rotation(Vector3::x() * std::f64::consts::FRAC_PI_2);
        assert!(s.eval(&lying, &[], &mut g) < s.eval(&standing, &[], &mut g) - 0.1);
    }
}
