//! From a simulated scene to the planner's inputs, and from a plan back to
//! something to execute: what a robot's perception and controller do.
//!
//! One depth camera looks at each table from the robot's side, above it
//! (like a head camera); the pick view gives the segmented object cloud and
//! the grasp-scene cloud (everything else it sees), the place view the
//! place-scene cloud and the place camera's origin. The planner never sees
//! the simulator's geometry.

use jpp_core::planner::{self, Plan};
use nalgebra::Point3;

use crate::camera::{Camera, render};
use crate::exec::{ExecPlan, Waypoint};
use crate::scene::{Scene, Table};
use crate::{Error, Result};

/// Image size of the bridge's cameras.
pub const IMAGE: [usize; 2] = [320, 240];

/// The camera looking at `table` from the robot's side.
pub fn table_camera(table: &Table) -> Camera {
    let [cx, cy] = table.centre;
    // From the robot (at the origin) towards the table, 0.45 m short of its
    // centre and 0.6 m above it.
    let d = (cx * cx + cy * cy).sqrt().max(1e-9);
    let (ux, uy) = (cx / d, cy / d);
    let eye = [cx - 0.45 * ux, cy - 0.45 * uy, table.height + 0.6];
    Camera::looking_at(eye, [cx, cy, table.height + 0.05], IMAGE[0], IMAGE[1], 60.0)
}

/// What the planner is given for moving `object` (a scene id) to the table
/// named `place_table`: clouds rendered with `seed`'s noise.
pub fn observe(scene: &Scene, object: &str, place_table: &str, seed: u64) -> Result<planner::Scene> {
    scene.validate()?;
    let i = scene.object_index(object).ok_or_else(|| Error::Invalid(format!("no object {object:?} in the scene")))?;
    let pick = scene
        .table(&scene.objects[i].table)
        .ok_or_else(|| Error::Invalid(format!("object {object:?} stands on no table")))?;
    let place = scene.table(place_table).ok_or_else(|| Error::Invalid(format!("no table named {place_table:?}")))?;
    let pick_cam = table_camera(pick);
    let pick_view = render(scene, &pick_cam, seed)?;
    let place_cam = table_camera(place);
    let place_view = render(scene, &place_cam, seed ^ 0x9e37_79b9)?;
    let object_cloud = pick_view.object_cloud(i);
    let grasp_cloud: Vec<Point3<f64>> = pick_view.environment_cloud(Some(i));
    let place_cloud = place_view.environment_cloud(Some(i));
    let place_labels = place_view.environment_labels(Some(i));
    let (hx, hy) = (place.size[0] / 2.0, place.size[1] / 2.0);
    Ok(planner::Scene {
        object: object_cloud,
        place: place_cloud,
        grasp: Some(grasp_cloud),
        table: planner::Table {
            min: [place.centre[0] - hx, place.centre[1] - hy],
            max: [place.centre[0] + hx, place.centre[1] + hy],
            z: place.height,
        },
        // The place camera's origin, so that the place SDF fills the
        // clutter's unseen backs (`tabletop`): the target corner lies
        // behind the clutter as this camera sees it. The grasp SDF keeps the
        // support fill: filling behind what the pick camera saw doubled the
        // grasps that did not rise (docs/results_analysis.md).
        camera: Some(Point3::from(place_cam.pose.iso().translation.vector)),
        grasp_camera: None,
        // The pick camera saw the object: the mirrored back loses what it
        // saw through.
        object_camera: Some(Point3::from(pick_cam.pose.iso().translation.vector)),
        // Which object each place point is on, as an instance segmentation
        // of the place view would say.
        place_labels: Some(place_labels),
    })
}

/// The plan as jpp-sim executes it: grasp and place at the planned joint
/// configurations, the transfer through via points. jpp-sim moves the palm
/// on straight lines between via points, so a joint-space transfer (RRT-Connect)
/// is passed densely — its timed samples every [`VIA_SPACING`] radians.
/// So is a straight palm line: its via points lie on the line, and the arm's
/// check goes on from the plan's joints at each. Without them the check
/// followed IK from the lift alone, which can leave the plan's branch of the
/// redundant arm (the planner seeds its IK along the line towards the
/// pre-place configuration) and lose poses the plan's joints reach.
pub fn exec_plan(plan: &Plan, object: &str) -> Result<ExecPlan> {
    if !plan.succeeded() {
        return Err(Error::Invalid(format!("plan did not succeed: {} ({})", plan.status.name(), plan.reason)));
    }
    let transfer =
        plan.trajectory.iter().find(|s| s.name == "transfer").map(|s| via_points(&s.positions)).unwrap_or_default();
    Ok(ExecPlan {
        object: object.to_string(),
        preshape: plan.preshape,
        grasp: Waypoint::Joints { q: plan.q_grasp.clone() },
        place: Waypoint::Joints { q: plan.q_place.clone() },
        transfer,
        object_pose: None,
        to_pregrasp: plan
            .trajectory
            .iter()
            .find(|s| s.name == "to_pregrasp")
            .map(|s| s.positions.clone())
            .unwrap_or_default(),
        descent_allowance: Some(plan.descent_allowance),
    })
}

/// Joint change between the via points of a joint-space transfer
/// (radians). jpp-sim passes via points without stopping, so they can be
/// dense enough for its straight palm legs to follow the checked joint path.
pub const VIA_SPACING: f64 = 0.05;

/// Interior samples of a joint path, at least [`VIA_SPACING`] apart (∞-norm).
fn via_points(path: &[Vec<f64>]) -> Vec<Waypoint> {
    let mut out = Vec::new();
    let Some(mut last) = path.first() else { return out };
    for q in path.iter().take(path.len().saturating_sub(1)).skip(1) {
        if q.iter().zip(last).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max) >= VIA_SPACING {
            out.push(Waypoint::Joints { q: q.clone() });
            last = q;
        }
    }
    out
}

/// [`exec_plan`] from a plan's JSON (as `jpp plan` writes it).
pub fn exec_plan_json(plan: &serde_json::Value, object: &str) -> Result<ExecPlan> {
    let status = plan["status"].as_str().unwrap_or("missing");
    if status != "success" {
        return Err(Error::Invalid(format!(
            "plan did not succeed: {status} ({})",
            plan["reason"].as_str().unwrap_or("no reason given")
        )));
    }
    let joints = |v: &serde_json::Value, what: &str| -> Result<Vec<f64>> {
        v.as_array()
            .and_then(|a| a.iter().map(|x| x.as_f64()).collect::<Option<Vec<f64>>>())
            .ok_or_else(|| Error::Invalid(format!("plan: '{what}' must be an array of numbers")))
    };
    // The joint positions of the trajectory's first segment named `name`
    // (empty without one).
    let positions = |name: &str| -> Result<Vec<Vec<f64>>> {
        let Some(seg) = plan["trajectory"].as_array().and_then(|t| t.iter().find(|s| s["segment"] == name)) else {
            return Ok(vec![]);
        };
        let what = format!("{name} position");
        Ok(seg["positions"]
            .as_array()
            .map(|a| a.iter().map(|q| joints(q, &what)).collect::<Result<Vec<_>>>())
            .transpose()?
            .unwrap_or_default())
    };
    let transfer = via_points(&positions("transfer")?);
    let to_pregrasp = positions("to_pregrasp")?;
    Ok(ExecPlan {
        object: object.to_string(),
        preshape: plan["preshape"]
            .as_f64()
            .ok_or_else(|| Error::Invalid("plan: 'preshape' must be a number".into()))?,
        grasp: Waypoint::Joints { q: joints(&plan["q_grasp"], "q_grasp")? },
        place: Waypoint::Joints { q: joints(&plan["q_place"], "q_place")? },
        transfer,
        object_pose: None,
        to_pregrasp,
        // (A plan written before the allowance was: the overshoot alone.)
        descent_allowance: match &plan["descent_allowance"] {
            serde_json::Value::Null => None,
            v => Some(v.as_f64().ok_or_else(|| Error::Invalid("plan: 'descent_allowance' must be a number".into()))?),
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    /// A successful plan's JSON whose transfer moves every joint 0.02 rad
    /// a position, from 0 to 0.2 rad (11 positions).
    fn plan_json(cartesian: bool) -> serde_json::Value {
        let positions: Vec<Vec<f64>> = (0..=10).map(|k| vec![0.02 * k as f64; 7]).collect();
        json!({
            "status": "success", "preshape": 0.0, "q_grasp": vec![0.0; 7], "q_place": vec![0.2; 7],
            "trajectory": [{"segment": "transfer", "cartesian": cartesian, "positions": positions}],
        })
    }

    #[test]
    fn a_transfer_reaches_the_executor_as_the_plans_joints_straight_or_searched() {
        for cartesian in [false, true] {
            let plan = exec_plan_json(&plan_json(cartesian), "o").unwrap();
            let via: Vec<Vec<f64>> = plan
                .transfer
                .iter()
                .map(|w| match w {
                    Waypoint::Joints { q } => q.clone(),
                    Waypoint::Palm { .. } => panic!("a palm waypoint where the plan has joints"),
                })
                .collect();
            // The interior positions at least VIA_SPACING (0.05 rad) from
            // the last one kept: 0.06, 0.12 and 0.18 rad.
            let expected: Vec<Vec<f64>> = [3, 6, 9].iter().map(|&k| vec![0.02 * k as f64; 7]).collect();
            assert_eq!(via, expected, "cartesian: {cartesian}");
            // A plan from before the descent allowance leaves it to the
            // executor's overshoot.
            assert_eq!(plan.descent_allowance, None);
        }
        let mut j = plan_json(false);
        j["descent_allowance"] = json!(0.02);
        assert_eq!(exec_plan_json(&j, "o").unwrap().descent_allowance, Some(0.02));
        j["descent_allowance"] = json!("deep");
        let e = exec_plan_json(&j, "o").unwrap_err();
        assert!(e.to_string().contains("'descent_allowance' must be a number"), "{e}");
    }
}
