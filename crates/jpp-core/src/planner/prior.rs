//! Starts for the solver: grasps from the MDN prior through IK, and
//! placements from the footprint prior (paper Sec. IV-D, Fig. 5).
//!
//! **Footprint prior.** The object's collision points and the hand's
//! spheres (at the sampled grasp) are projected to the table plane around
//! the object's origin; the clutter on the table is projected to a 2-D
//! occupancy grid and dilated by the object clearance. For each of
//! [`YAWS`] turns about the vertical the footprint is slid over every cell
//! (a binary correlation): cells where no footprint cell meets the clutter,
//! and the object's cells stay on the table, are collision-free placements.
//! They are ranked by the task cost H and thinned so that the kept ones are
//! spread out.
//!
//! **Grasp samples at contact.** An MDN sample is a commanded palm pose,
//! and the approach to it stops at the first touch; samples inside the
//! object model are backed off to that point ([`backed_off`]) before IK,
//! so that they start feasible on the grasp side.

use std::collections::HashSet;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rayon::prelude::*;

use super::costs::PoseGradient;
use super::problem::Shared;
use super::robot::SpherePoses;
use crate::grasp::GraspConfig;

/// Turns tried by the footprint prior.
pub const YAWS: usize = 12;

/// A placement candidate: the place transform (seen → placed).
#[derive(Clone, Debug)]
pub(crate) struct PlaceCandidate {
    pub t: Isometry3<f64>,
}

/// The place transform turning the seen object by `yaw` about the vertical
/// through its origin and moving its origin to `(x, y)` at rest height.
pub(crate) fn upright_transform(sh: &Shared, x: f64, y: f64, yaw: f64) -> Isometry3<f64> {
    let obj = &sh.scene.object;
    let c = obj.frame.pose.translation.vector;
    let gap = 0.5 * (sh.opts.rest_gap[0] + sh.opts.rest_gap[1]);
    let target = Vector3::new(x, y, c.z - obj.support_z + sh.scene.table.z + gap);
    let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
    Isometry3::from_parts(Translation3::from(target - r * c), r)
}

/// Collision-free upright placements for the grasp at `q_g` with preshape
/// `s`, best task cost first, at most `max`. When there is none, the
/// placements on the table ignoring the clutter (so that the solver, not
/// the prior, says what is in the way).
pub(crate) fn footprint_candidates(sh: &Shared, q_g: &[f64], s: f64, max: usize) -> Vec<PlaceCandidate> {
    let free = candidates(sh, q_g, s, max, true);
    if free.is_empty() { candidates(sh, q_g, s, max, false) } else { free }
}

fn candidates(sh: &Shared, q_g: &[f64], s: f64, max: usize, avoid_clutter: bool) -> Vec<PlaceCandidate> {
    let t = sh.scene.table;
    let cell = sh.opts.prior_cell;
    let nx = ((t.max[0] - t.min[0]) / cell).floor() as usize;
    let ny = ((t.max[1] - t.min[1]) / cell).floor() as usize;
    if nx == 0 || ny == 0 {
        return vec![];
    }
    let index = |x: f64, y: f64| -> Option<(usize, usize)> {
        let (i, j) = (((x - t.min[0]) / cell).floor(), ((y - t.min[1]) / cell).floor());
        (i >= 0.0 && j >= 0.0 && (i as usize) < nx && (j as usize) < ny).then_some((i as usize, j as usize))
    };
    // Clutter occupancy, dilated by the clearance.
    let mut blocked = vec![false; nx * ny];
    // (The dilation is clamped to the grid: a clearance wider than the
    // table blocks it all, in as many steps as it has cells.)
    let dilate = (sh.object_clearance() / cell).ceil().min((nx + ny) as f64) as isize;
    let mut top = t.z;
    for p in &sh.scene.clutter {
        top = top.max(p.z);
        if let Some((i, j)) = index(p.x, p.y) {
            let (i, j) = (i as isize, j as isize);
            for a in (i - dilate).max(0)..=(i + dilate).min(nx as isize - 1) {
                for b in (j - dilate).max(0)..=(j + dilate).min(ny as isize - 1) {
                    blocked[a as usize * ny + b as usize] = true;
                }
            }
        }
    }
    // Footprint offsets from the object origin: object points (must be on
    // the table) and low hand spheres (must only miss the clutter).
    let obj = &sh.scene.object;
    let c = obj.frame.pose.translation.vector;
    let lift = sh.scene.table.z - obj.support_z;
    let mut offsets: Vec<(Vector3<f64>, bool)> = obj.points.iter().map(|p| (p.coords - c, true)).collect();
    let diagonal = cell * ((nx * nx + ny * ny) as f64).sqrt();
    let mut sp = SpherePoses::default();
    if sh.robot.spheres(q_g, s, &mut sp).is_ok() {
        for (i, p) in sp.centers.iter().enumerate() {
            let r = sh.robot.radii()[i] + sh.opts.hand_clearance;
            if !sh.robot.on_hand[i] || p.z + lift - r > top + sh.opts.hand_clearance {
                continue;
            }
            // An offset farther from the object than the grid's diagonal
            // lands off the grid at every yaw, where nothing is blocked:
            // the disc is walked no wider than that (a hand clearance wider
            // than the table adds nothing more).
            let off = (p.coords - c).xy().norm();
            let k = (r / cell).ceil().min(((diagonal + off) / cell).ceil() + 1.0) as isize;
            for di in -k..=k {
                for dj in -k..=k {
                    let d = Vector3::new(di as f64 * cell, dj as f64 * cell, 0.0);
                    if d.norm() <= r {
                        offsets.push((p.coords - c + d, false));
                    }
                }
            }
        }
    }
    let margin = sh.opts.footprint_margin;
    let mut found = Vec::new();
    for k in 0..YAWS {
        let yaw = std::f64::consts::TAU * k as f64 / YAWS as f64;
        let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
        // Offsets in cells, deduplicated; object cells also keep their metric offset.
        let mut cells: HashSet<(isize, isize, bool)> = HashSet::new();
        let mut metric: Vec<(f64, f64)> = Vec::new();
        for (o, on_table) in &offsets {
            let r = rot * o;
            cells.insert(((r.x / cell).round() as isize, (r.y / cell).round() as isize, *on_table));
            if *on_table {
                metric.push((r.x, r.y));
            }
        }
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for (x, y) in &metric {
            lo = [lo[0].min(*x), lo[1].min(*y)];
            hi = [hi[0].max(*x), hi[1].max(*y)];
        }
        for i in 0..nx {
            for j in 0..ny {
                let (x, y) = (t.min[0] + (i as f64 + 0.5) * cell, t.min[1] + (j as f64 + 0.5) * cell);
                // The object stays on the table (with the margin).
                if x + lo[0] < t.min[0] + margin
                    || x + hi[0] > t.max[0] - margin
                    || y + lo[1] < t.min[1] + margin
                    || y + hi[1] > t.max[1] - margin
                {
                    continue;
                }
                let free = !avoid_clutter
                    || cells.iter().all(|&(di, dj, _)| {
                        let (a, b) = (i as isize + di, j as isize + dj);
                        a < 0 || b < 0 || a as usize >= nx || b as usize >= ny || !blocked[a as usize * ny + b as usize]
                    });
                if free {
                    let tr = upright_transform(sh, x, y, yaw);
                    let pose = tr * obj.frame.pose;
                    let pts: Vec<Point3<f64>> = obj.points.iter().map(|p| tr * p).collect();
                    let cost = sh.cost.eval(&pose, &pts, &mut PoseGradient::default());
                    found.push((cost, i, j, k, tr));
                }
            }
        }
    }
    found.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Thin: keep candidates at least 3 cells from a kept one of the same
    // yaw, and at most two yaws per cell neighbourhood, so that when the
    // best spot is out of reach the next ones are elsewhere.
    let mut kept: Vec<(usize, usize, usize)> = Vec::new();
    let mut out = Vec::new();
    for (_, i, j, k, tr) in found {
        if out.len() >= max {
            break;
        }
        let near = |&&(a, b, _): &&(usize, usize, usize)| a.abs_diff(i) < 3 && b.abs_diff(j) < 3;
        if kept.iter().filter(near).any(|&(_, _, y)| y == k) || kept.iter().filter(near).count() >= 2 {
            continue;
        }
        kept.push((i, j, k));
        out.push(PlaceCandidate { t: tr });
    }
    out
}

/// The prior's samples are commanded palm poses: the data set's labeller,
/// like a force-limited arm, approaches each along the palm's x axis and
/// stops where the hand first touches something, so many of the prior's
/// best lie inside the object model, where the grasp-side constraints
/// reject them. Each such sample is backed off to where its approach stops
/// ([`at_contact`], at most `grasp_backoff`); one that cannot be is kept
/// as drawn.
pub(crate) fn backed_off(sh: &Shared, samples: &[GraspConfig], home: &[f64]) -> Vec<GraspConfig> {
    let (frame, o) = (&sh.scene.object.frame, &sh.opts);
    samples
        .par_iter()
        .map(|g| {
            let local = hand_spheres_in_palm(sh, home, g.preshape)?;
            let x = at_contact(sh, &g.palm_world(frame), &local, o.hand_object_clearance, o.grasp_backoff)?;
            Some(GraspConfig::from_world(frame, &x, g.preshape))
        })
        .zip(samples)
        .map(|(b, g)| b.unwrap_or(*g))
        .collect()
}

/// The open hand's spheres on the hand, in the palm frame, at preshape
/// `s`: (centre, radius).
pub(crate) fn hand_spheres_in_palm(sh: &Shared, home: &[f64], s: f64) -> Option<Vec<(Point3<f64>, f64)>> {
    let palm = sh.robot.palm(home).ok()?;
    let mut sp = SpherePoses::default();
    sh.robot.spheres(home, s, &mut sp).ok()?;
    let inv = palm.inverse();
    let r = sh.robot.radii();
    Some((0..r.len()).filter(|&i| sh.robot.on_hand[i]).map(|i| (inv * sp.centers[i], r[i])).collect())
}

/// Backs `palm` off along its approach (the palm's x axis) until the hand's
/// spheres (`local`, palm frame) clear the object model by `clearance`:
/// where an approach that stops at the first touch stops. `None` when it is
/// still inside after `max_back` metres.
pub(crate) fn at_contact(
    sh: &Shared,
    palm: &Isometry3<f64>,
    local: &[(Point3<f64>, f64)],
    clearance: f64,
    max_back: f64,
) -> Option<Isometry3<f64>> {
    let Some(sdf) = sh.scene.object_sdf.as_ref() else { return Some(*palm) };
    let back = |t: f64| palm * Isometry3::translation(-t, 0.0, 0.0);
    let margin = |t: f64| {
        let x = back(t);
        local.iter().map(|(p, r)| sdf.field().sample(&(x * p)).distance - r - clearance).fold(f64::INFINITY, f64::min)
    };
    if margin(0.0) >= 0.0 {
        return Some(*palm);
    }
    const STEP: f64 = 0.005;
    let mut lo = 0.0;
    let mut t = STEP;
    loop {
        // The last step ends at `max_back` itself (below one step, or
        // between two), as "at most this far" says.
        let t_here = if t <= max_back + 1e-12 { t } else { max_back };
        if margin(t_here) >= 0.0 {
            // Bisect to 0.3 mm, keeping the clear end.
            let mut hi = t_here;
            while hi - lo > 3e-4 {
                let mid = 0.5 * (lo + hi);
                if margin(mid) >= 0.0 { hi = mid } else { lo = mid }
            }
            return Some(back(hi));
        }
        if t_here >= max_back - 1e-12 {
            return None;
        }
        lo = t_here;
        t += STEP;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::Task;
    use crate::planner::problem::tests::shared;
    use crate::planner::robot::HandArm;
    use nalgebra::Isometry3;

    #[test]
    fn footprint_candidates_are_on_the_table_clear_of_clutter_and_ranked() {
        let sh = shared(&Task::Target { position: Point3::new(0.45, 0.2, 0.09), yaw: 0.0, yaw_weight: 0.0 });
        // A top grasp above the object, by IK.
        let c = sh.scene.object.frame.pose.translation.vector;
        let palm = Isometry3::from_parts(
            Translation3::new(c.x, c.y, c.z + 0.16),
            crate::grasp::palm_rotation(&-Vector3::z(), &Vector3::y()).unwrap(),
        );
        let robot = HandArm::bundled(Isometry3::identity()).unwrap();
        let q = robot.ik(&palm, &robot.home, 10, 1).unwrap();
        let found = footprint_candidates(&sh, &q, 0.0, 20);
        assert!(found.len() >= 10, "{}", found.len());
        let t = sh.scene.table;
        let mut last = f64::NEG_INFINITY;
        for cand in &found {
            let pose = cand.t * sh.scene.object.frame.pose;
            let pts: Vec<Point3<f64>> = sh.scene.object.points.iter().map(|p| cand.t * p).collect();
            let h = sh.cost.eval(&pose, &pts, &mut PoseGradient::default());
            assert!(h >= last - 1e-12, "not ranked by cost");
            last = h;
            // Upright, on the table, not overlapping any clutter point in plan view (brute force).
            assert!((cand.t.rotation * Vector3::z()).z > 1.0 - 1e-9);
            for p in &pts {
                assert!(p.x >= t.min[0] && p.x <= t.max[0] && p.y >= t.min[1] && p.y <= t.max[1]);
                let d = sh.scene.clutter.iter().map(|q| (p.xy() - q.xy()).norm()).fold(f64::INFINITY, f64::min);
                assert!(d > 0.005, "placed point {p:?} within {d:.4} m of clutter in plan view");
            }
        }
        // The best is the free cell nearest the target (the target is free here).
        let best = (found[0].t * sh.scene.object.frame.pose).translation.vector;
        assert!((best.xy() - nalgebra::Vector2::new(0.45, 0.2)).norm() < 0.03, "{best:?}");
    }

    /// The margin of the hand's spheres off the object model, computed
    /// here from the SDF directly.
    fn clearance(sh: &Shared, palm: &Isometry3<f64>, local: &[(Point3<f64>, f64)]) -> f64 {
        let sdf = sh.scene.object_sdf.as_ref().unwrap();
        local.iter().map(|(p, r)| sdf.field().sample(&(palm * p)).distance - r).fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn a_grasp_inside_the_object_is_backed_off_to_where_its_approach_stops() {
        let sh = shared(&Task::Target { position: Point3::new(0.45, 0.2, 0.09), yaw: 0.0, yaw_weight: 0.0 });
        let robot = HandArm::bundled(Isometry3::identity()).unwrap();
        let local = hand_spheres_in_palm(&sh, &robot.home, 0.3).unwrap();
        // The test object is a 4 × 9 × 17.5 cm box; a top grasp with the
        // palm 5 cm below its top, approaching down.
        let c = sh.scene.object.frame.pose.translation.vector;
        let top = sh.scene.object.points.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
        let rot = crate::grasp::palm_rotation(&-Vector3::z(), &Vector3::x()).unwrap();
        let palm = Isometry3::from_parts(Translation3::new(c.x, c.y, top - 0.05), rot);
        assert!(clearance(&sh, &palm, &local) < -0.02, "the start should be well inside");
        let x = at_contact(&sh, &palm, &local, 0.0, 0.3).expect("backed off");
        // Same orientation, moved straight back along the approach (up).
        assert!(x.rotation.angle_to(&palm.rotation) < 1e-12);
        let d = x.translation.vector - palm.translation.vector;
        assert!(d.xy().norm() < 1e-12 && d.z > 0.0, "{d:?}");
        assert!(clearance(&sh, &x, &local) >= 0.0);
        // Brute force: the first clear offset on a 0.1 mm grid.
        let back = |t: f64| palm * Isometry3::translation(-t, 0.0, 0.0);
        let first = (0..3000).map(|k| k as f64 * 1e-4).find(|&t| clearance(&sh, &back(t), &local) >= 0.0).unwrap();
        assert!((d.z - first).abs() < 5e-4, "backed off {:.4} m, brute force {first:.4} m", d.z);
        // A clearance asks for more room; a grasp already clear is kept.
        let x2 = at_contact(&sh, &palm, &local, 0.01, 0.3).unwrap();
        assert!(x2.translation.z > x.translation.z + 0.005);
        let above = back(first + 0.05);
        assert_eq!(at_contact(&sh, &above, &local, 0.0, 0.3), Some(above));
        // Too little room to back off: none.
        assert_eq!(at_contact(&sh, &palm, &local, 0.0, first * 0.5), None);
        // Room that ends between two 5 mm steps, or below the first: the
        // last step is `max_back` itself, so a limit just past the clear
        // offset backs off to it, whatever the step.
        for extra in [0.0005, 0.002] {
            let limit = first + extra;
            let x = at_contact(&sh, &palm, &local, 0.0, limit).unwrap_or_else(|| panic!("none within {limit:.4} m"));
            let d = x.translation.z - palm.translation.z;
            assert!(d <= limit + 1e-12 && clearance(&sh, &x, &local) >= 0.0, "{d} within {limit}");
        }
    }
}
