//! Runs one benchmark trial as `jpp bench` and the `sweep` example run it
//! (`Bench::trace_trial`) and prints, step by step, the plan and the
//! motion phase by phase: where the palm and the moved object were, and
//! the object's pose in the palm, against the plan's, and the open hand's
//! spheres nearest the true object at the planned grasp (their clearance
//! from the true shapes and from the planner's object model), and whether
//! the plan's own joints, segment by segment, touch the scene as it was at
//! the start (so that an arm collision jpp-sim reports can be told apart
//! from one of the arm jpp-sim's IK finds along the executed palm path).
//! The loop for finding out why one failure of `sweep` happened.
//!
//! ```sh
//! cargo run -p jpp-sim --example trace_trial -- unreachable-target joint 10 7 0
//! ```
//!
//! Arguments: SUITE PLANNER TRIAL SEED PLANNER_SEED [IN_HAND_CORRECTION],
//! the last in metres (`Thresholds::in_hand_correction`; default: jpp-sim's).

use jpp_core::planner::{HandArm, SceneModel, SpherePoses};
use jpp_sim::arm::{ArmModel, PosedSolid};
use jpp_sim::bench::{Bench, Contender, Suite, observe_seed, trial_scene};
use jpp_sim::bridge::observe;
use jpp_sim::camera::{Hit, scene_shapes};
use jpp_sim::object::ObjectSpec;
use jpp_sim::pose::to_rapier;
use jpp_sim::scene::Scene;
use jpp_sim::solid::{self, Solid};
use nalgebra::{Isometry3, Point3, Vector3};
use rapier3d::parry::query;
use rapier3d::parry::shape::Ball;

/// Signed distance (negative: how deep inside) from a ball at `c` of
/// radius `r` to the object's true shapes at `pose`.
fn true_clearance(object: &ObjectSpec, pose: &Isometry3<f64>, c: &Point3<f64>, r: f64) -> f64 {
    let ball = Ball::new(r as f32);
    let at = to_rapier(&Isometry3::translation(c.x, c.y, c.z));
    object
        .shapes()
        .iter()
        .filter_map(|(shape, part)| {
            query::contact(&at, &ball, &to_rapier(&(pose * part)), shape.as_ref(), 1.0).ok().flatten()
        })
        .map(|contact| contact.dist as f64)
        .fold(f64::INFINITY, f64::min)
}

/// The scene's tables and every part of every object, as jpp-sim's exact
/// solids where they stand (`camera::scene_shapes`, the shapes the camera
/// renders), each named by its table or object.
type Named = Vec<(String, PosedSolid)>;
fn named_solids(scene: &Scene) -> anyhow::Result<(Named, Named)> {
    let (mut tables, mut parts) = (Vec::new(), Vec::new());
    for (hit, shape, x) in scene_shapes(scene) {
        let solid = (Solid::of(shape.as_ref())?, x);
        match hit {
            Hit::Table(i) => tables.push((scene.tables[i].name.clone(), solid)),
            Hit::Object(i) => parts.push((scene.objects[i].id.clone(), solid)),
            _ => {}
        }
    }
    Ok((tables, parts))
}

fn show(what: &str, x: &Isometry3<f64>) -> String {
    let t = x.translation.vector;
    let z = x.rotation * Vector3::z();
    let a = x.rotation * Vector3::x();
    format!(
        "{what} at ({:+.3}, {:+.3}, {:+.3}), x axis ({:+.2}, {:+.2}, {:+.2}), z axis ({:+.2}, {:+.2}, {:+.2})",
        t.x, t.y, t.z, a.x, a.y, a.z, z.x, z.y, z.z
    )
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (args, correction) = match args.as_slice() {
        [a @ .., c] if a.len() == 5 => (a, Some(c.parse::<f64>()?)),
        a => (a, None),
    };
    let [suite, planner, trial, seed, planner_seed] = args else {
        anyhow::bail!("usage: trace_trial SUITE PLANNER TRIAL SEED PLANNER_SEED [IN_HAND_CORRECTION]");
    };
    let mut bench = Bench::bundled()?;
    if let Some(c) = correction {
        bench.thresholds.in_hand_correction = c;
    }
    bench.options.seed = planner_seed.parse()?;
    let suite = Suite::parse(suite)?;
    // A planner's name, or `sequential-matched` (as `jpp bench` runs it).
    let kind: Contender = planner.parse()?;
    let (k, seed): (usize, u64) = (trial.parse()?, seed.parse()?);
    // The clutter first: planning and physics take a while.
    let (scene, _) = trial_scene(suite, k, seed)?;
    println!("clutter on the place table:");
    for c in scene.objects.iter().filter(|c| c.table == "place") {
        println!("  {:>20} {}", c.object.name, show("", &c.pose.iso()));
    }
    let (record, traces) = bench.trace_trial(suite, k, seed, kind)?;
    let arm = ArmModel::bundled()?;
    // The bench's robot (`Planner::bundled` builds it so), without loading the networks again.
    let robot = HandArm::bundled(Isometry3::identity())?;
    for (n, (step, trace)) in record.steps.iter().zip(&traces).enumerate() {
        let id = &trace.object_id;
        let plan = &trace.plan;
        println!(
            "step {id}: plan {} ({}), F = {:.3}, preshape {:.2}",
            plan.status.name(),
            plan.reason,
            plan.grasp_probability,
            plan.preshape
        );
        // The motion's segments: how each was found (a straight palm line or
        // a joint-space path) and how many joint vectors it has.
        for seg in &plan.trajectory {
            let how = if seg.cartesian { "straight palm line" } else { "joint-space path" };
            println!("  segment {:>11}: {how}, {} positions", seg.name, seg.positions.len());
        }
        let Some(out) = &trace.outcome else { continue };
        let o = trace.start.objects.iter().find(|o| &o.id == id).ok_or_else(|| anyhow::anyhow!("no object {id}"))?;
        println!("object {id} ({})", o.object.name);
        let start = o.pose.iso();
        let planned_in_palm = plan.grasp_palm.inverse() * start;
        println!("{}", show("grasp palm", &plan.grasp_palm));
        println!("{}", show("place palm", &plan.place_palm));
        println!("{}", show("object start", &start));
        println!("{}", show("object planned", &(plan.place_palm * planned_in_palm)));
        println!("{}", show("planned object in palm", &planned_in_palm));
        // The open hand at the planned grasp: its spheres' clearance from
        // the planner's object model and from the true object, worst first.
        let clouds = observe(&trace.start, id, "place", observe_seed(seed, k, n))?;
        let model = SceneModel::build(&clouds, &bench.options.scene)?;
        let mut sp = SpherePoses::default();
        robot.spheres(&plan.q_grasp, plan.preshape, &mut sp)?;
        let mut rows: Vec<(f64, f64, usize)> = (0..robot.radii().len())
            .filter(|&i| robot.on_hand[i])
            .map(|i| {
                let (c, r) = (sp.centers[i], robot.radii()[i]);
                let m = model.object_sdf.as_ref().map_or(f64::INFINITY, |s| s.field().sample(&c).distance - r);
                (true_clearance(&o.object, &start, &c, r), m, i)
            })
            .collect();
        rows.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (t, m, i) in rows.iter().take(4) {
            let local = plan.grasp_palm.inverse() * sp.centers[*i];
            println!(
                "hand sphere {i:>3} at ({:+.3}, {:+.3}, {:+.3}) in the palm: true clearance {t:+.4}, model {m:+.4}",
                local.x, local.y, local.z
            );
        }
        // The way to the pre-grasp: where along it the open hand comes
        // nearest the true object (its spheres, against the true shapes and
        // the planner's model, and jpp-sim's exact hand shapes).
        let (tables, parts) = named_solids(&trace.start)?;
        if let Some(seg) = plan.trajectory.iter().find(|s| s.name == "to_pregrasp") {
            let hand = jpp_sim::hand::HandModel::bundled()?;
            let shapes = hand.open_shapes(plan.preshape)?;
            let mut worst: Option<(f64, f64, f64, usize, String)> = None;
            // As jpp-sim checks it: no two configurations in a row more
            // than PATH_CHECK_STEP apart.
            let path = jpp_sim::exec::densified(&seg.positions, jpp_sim::exec::PATH_CHECK_STEP);
            for (j, q) in path.iter().enumerate() {
                robot.spheres(q, plan.preshape, &mut sp)?;
                let (mut t, mut m) = (f64::INFINITY, f64::INFINITY);
                for i in (0..robot.radii().len()).filter(|&i| robot.on_hand[i]) {
                    let (c, r) = (sp.centers[i], robot.radii()[i]);
                    t = t.min(true_clearance(&o.object, &start, &c, r));
                    let d = model.object_sdf.as_ref().map_or(f64::INFINITY, |s| s.field().sample(&c).distance - r);
                    m = m.min(d);
                }
                let palm = robot.palm(q)?;
                // Every object of the scene, the one to be picked too, and
                // the tables (the signed distance: negative, how deep).
                let nearest = |gap: &dyn Fn(&Solid, &Isometry3<f64>) -> f64| {
                    shapes.iter().map(|(_, (sh, x))| gap(sh, &(palm * x))).fold(f64::INFINITY, f64::min)
                };
                let gaps = parts
                    .iter()
                    .map(|(name, (b, xb))| (name, nearest(&|sh, xw| solid::distance(sh, xw, b, xb))))
                    .chain(
                        tables
                            .iter()
                            .map(|(name, (tb, xt))| (name, nearest(&|sh, xw| solid::signed_distance(sh, xw, tb, xt)))),
                    );
                for (name, exact) in gaps {
                    if worst.as_ref().is_none_or(|w| exact < w.2) {
                        worst = Some((t, m, exact, j, name.clone()));
                    }
                }
            }
            if let Some((t, m, exact, j, what)) = worst {
                println!(
                    "to_pregrasp: the open hand nearest an object at check {j} of {} (the plan's {} positions, \
                     densified): the exact hand shapes {exact:.4} from {what}; there, the hand spheres' true \
                     clearance from {id} {t:+.4}, model {m:+.4}",
                    path.len(),
                    seg.positions.len()
                );
            }
        }
        // The plan's own joints, segment by segment, against the scene as
        // it was at the start (jpp-sim's exact link shapes; the object in
        // the hand left out where the segment carries it): whether a
        // collision jpp-sim reports is the plan's or comes from the arm
        // jpp-sim found by IK of the palm path.
        let base = trace.start.robot_base.iso();
        for seg in &plan.trajectory {
            let (names, obstacles): (Vec<&String>, Vec<PosedSolid>) = tables
                .iter()
                .chain(&parts)
                .filter(|(name, _)| !(seg.carrying && name == id))
                .map(|(name, s)| (name, s.clone()))
                .unzip();
            let path = jpp_sim::exec::densified(&seg.positions, jpp_sim::exec::PATH_CHECK_STEP);
            let hit = path.iter().enumerate().find_map(|(j, q)| {
                let hits = arm.collisions(&base, q, &obstacles).ok()?;
                (!hits.is_empty()).then(|| {
                    let pairs: Vec<String> = hits.iter().map(|(link, o)| format!("{link}-{}", names[*o])).collect();
                    (j, pairs.join(", "))
                })
            });
            match hit {
                Some((j, pairs)) => {
                    println!("plan's joints, {:>11}: first touch at {j} of {}: {pairs}", seg.name, path.len())
                }
                None => println!("plan's joints, {:>11}: clear ({} checks)", seg.name, path.len()),
            }
        }
        for p in &out.phases {
            println!("{:>9} t={:6.2} {}", p.phase, p.time, show("palm", &p.palm.iso()));
            println!("{:>18} {}", "", show("object", &p.object.iso()));
            println!("{:>18} {}", "", show("in palm", &(p.palm.iso().inverse() * p.object.iso())));
        }
        println!("grasp: {:?}", out.grasp);
        println!("place: {:?}", out.place);
        println!("arm: {:?}", out.arm);
        println!("recorded: {}", if step.failure.is_empty() { "placed" } else { &step.failure });
    }
    Ok(())
}
