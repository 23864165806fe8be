//! Runs one benchmark trial as `jpp bench` and the `sweep` example run it
//! (`Bench::trace_trial`) and prints, step by step, the plan and the
//! motion phase by phase: where the palm and the moved object were, and
//! the object's pose in the palm, against the plan's. The loop for finding
//! out why one failure of `sweep` happened.
//!
//! ```sh
//! cargo run -p jpp-sim --example trace_trial -- unreachable-target joint 10 7 0
//! ```
//!
//! Arguments: SUITE PLANNER TRIAL SEED PLANNER_SEED [IN_HAND_CORRECTION],
//! the last in metres (`Thresholds::in_hand_correction`; default: jpp-sim's).

use jpp_core::planner::PlannerKind;
use jpp_sim::bench::{Bench, Suite, trial_scene};
use nalgebra::{Isometry3, Vector3};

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
    let kind: PlannerKind = planner.parse().map_err(anyhow::Error::msg)?;
    let (k, seed): (usize, u64) = (trial.parse()?, seed.parse()?);
    // The clutter first: planning and physics take a while.
    let (scene, _) = trial_scene(suite, k, seed)?;
    println!("clutter on the place table:");
    for c in scene.objects.iter().filter(|c| c.table == "place") {
        println!("  {:>20} {}", c.object.name, show("", &c.pose.iso()));
    }
    let (record, traces) = bench.trace_trial(suite, k, seed, kind)?;
    for (step, trace) in record.steps.iter().zip(&traces) {
        let id = &trace.object_id;
        let plan = &trace.plan;
        println!(
            "step {id}: plan {} ({}), F = {:.3}, preshape {:.2}",
            plan.status.name(),
            plan.reason,
            plan.grasp_probability,
            plan.preshape
        );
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
