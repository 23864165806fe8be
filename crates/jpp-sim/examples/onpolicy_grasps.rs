//! On-policy grasp data: the benchmark's suites with objects from the
//! training split, planned and executed as `jpp bench` does them, and the
//! grasps the planner chose labelled, in the data set's format
//! (`jpp_sim::dataset`, one view per planned step: the voxels the planner
//! saw). The shipped networks were trained on grasps sampled around the
//! object; these are the grasps the planner picks, where its ratings and
//! physics disagree (docs/results_analysis.md).
//!
//! ```sh
//! cargo run -p jpp-sim --example onpolicy_grasps -- unreachable-target 200 7 data/onpolicy \
//!     planner=joint planner_seed=0 perturb=16
//! ```
//!
//! Arguments: SUITE TRIALS SEED OUT, then `planner=` (joint), `planner_seed=`
//! (0), `perturb=` (16: labelled neighbours of each chosen grasp),
//! `first=` (0: the first trial index; training-split scenes of other seeds
//! than the benchmark's are new scenes anyway), `models=DIR` (plan with the
//! networks in DIR, e.g. a head fine-tuned on a first round of this data).
//!
//! Families in `family.npy`: 3, the chosen grasp labelled by its execution
//! in the scene (held through the lift and the transfer); 4, the chosen
//! grasp labelled alone on the table by `label_grasp` with the executor's
//! approach; 5, a neighbour of it (palm moved by 1 cm and turned by 0.1 rad
//! standard deviation per axis) labelled the same way.

use jpp_core::grasp::{GraspConfig, ObjectFrame, voxelize_in};
use jpp_core::planner::PlannerKind;
use jpp_sim::bench::{Bench, StepTrace, Suite, observe_seed};
use jpp_sim::bridge::{observe, table_camera};
use jpp_sim::dataset::{ViewData, ViewRecord, write};
use jpp_sim::exec::{Grasp, LabelApproach, LabelOptions, label_grasp};
use jpp_sim::hand::HandModel;
use jpp_sim::object::Split;
use jpp_sim::pose::Pose;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;

/// The palm moved by `sd_p` (m) and turned by `sd_r` (rad) per axis, in the world.
fn neighbour(
    palm: &Isometry3<f64>,
    sd_p: f64,
    sd_r: f64,
    rng: &mut Xoshiro256PlusPlus,
) -> anyhow::Result<Isometry3<f64>> {
    let (np, nr) = (Normal::new(0.0, sd_p)?, Normal::new(0.0, sd_r)?);
    let dp = Vector3::new(np.sample(rng), np.sample(rng), np.sample(rng));
    let dr = UnitQuaternion::from_scaled_axis(Vector3::new(nr.sample(rng), nr.sample(rng), nr.sample(rng)));
    Ok(Isometry3::from_parts(Translation3::from(palm.translation.vector + dp), dr * palm.rotation))
}

fn step_view(
    hand: &HandModel,
    trace: &StepTrace,
    (seed, k, step): (u64, usize, usize),
    perturb: usize,
) -> anyhow::Result<Option<ViewData>> {
    let Some(out) = &trace.outcome else { return Ok(None) };
    let scene = &trace.start;
    let i = scene.object_index(&trace.object_id).ok_or_else(|| anyhow::anyhow!("no {}", trace.object_id))?;
    let obj = &scene.objects[i];
    // The clouds the planner was given (the same seed, the same scene).
    let clouds = observe(scene, &trace.object_id, "place", observe_seed(seed, k, step))?;
    let frame = ObjectFrame::from_cloud(&clouds.object)?;
    let grid = voxelize_in(&clouds.object, &frame);
    let config = |palm: &Isometry3<f64>| {
        GraspConfig::from_world(&frame, palm, trace.plan.preshape).to_vector().map(|x| x as f32)
    };
    let chosen = trace.plan.grasp_palm;
    let fell = out.place.as_ref().is_some_and(|p| p.reason.contains("fell out of the hand"));
    let mut grasps = vec![(config(&chosen), out.grasp.success && !fell, 3u8)];
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed ^ ((k as u64) << 20) ^ step as u64);
    for n in 0..=perturb {
        let palm = if n == 0 { chosen } else { neighbour(&chosen, 0.01, 0.1, &mut rng)? };
        let opts = LabelOptions {
            seed: seed ^ ((k as u64) << 24) ^ ((step as u64) << 16) ^ n as u64,
            approach: LabelApproach::Executed,
            ..LabelOptions::default()
        };
        let g = Grasp { palm: Pose::from_iso(&palm), preshape: trace.plan.preshape };
        let label = label_grasp(hand, &obj.object, &obj.pose, &g, &opts)?;
        grasps.push((config(&palm), label.success, if n == 0 { 4 } else { 5 }));
    }
    let table = scene.table(&obj.table).ok_or_else(|| anyhow::anyhow!("no table {}", obj.table))?;
    Ok(Some(ViewData {
        record: ViewRecord {
            object: obj.object.name.clone(),
            split: obj.object.split(),
            camera: table_camera(table),
            points: clouds.object.len(),
        },
        voxels: grid.occupancy.iter().map(|&v| v as u8).collect(),
        extent: [frame.extent.x as f32, frame.extent.y as f32, frame.extent.z as f32],
        grasps,
    }))
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [suite, trials, seed, out, rest @ ..] = args.as_slice() else {
        anyhow::bail!(
            "usage: onpolicy_grasps SUITE TRIALS SEED OUT [planner=joint] [planner_seed=0] [perturb=16] [first=0] \
             [models=DIR]"
        );
    };
    let suite = Suite::parse(suite)?;
    let (trials, seed): (usize, u64) = (trials.parse()?, seed.parse()?);
    let (mut kind, mut perturb, mut first) = (PlannerKind::Joint, 16usize, 0usize);
    // `models=DIR` plans with the networks in DIR: a second round of data
    // from the planner as a fine-tuned head steers it (DAgger's loop).
    let mut bench = match rest.iter().find_map(|kv| kv.strip_prefix("models=")) {
        Some(dir) => Bench::with_models(std::path::Path::new(dir))?,
        None => Bench::bundled()?,
    };
    bench.objects = Split::Train;
    for kv in rest {
        let (key, v) = kv.split_once('=').ok_or_else(|| anyhow::anyhow!("{kv}: not key=value"))?;
        match key {
            "planner" => kind = v.parse().map_err(anyhow::Error::msg)?,
            "planner_seed" => bench.options.seed = v.parse()?,
            "perturb" => perturb = v.parse()?,
            "first" => first = v.parse()?,
            "models" => {}
            _ => anyhow::bail!("unknown setting {key}"),
        }
    }
    let hand = HandModel::bundled()?;
    let per_trial: Vec<(Vec<ViewData>, usize, usize)> = (first..first + trials)
        .into_par_iter()
        .map(|k| -> anyhow::Result<_> {
            let (record, traces) = bench.trace_trial(suite, k, seed, kind)?;
            let placed = record.steps.iter().filter(|s| s.place_success).count();
            let mut views = Vec::new();
            for (step, t) in traces.iter().enumerate() {
                views.extend(step_view(&hand, t, (seed, k, step), perturb)?);
            }
            Ok((views, record.steps.len(), placed))
        })
        .collect::<anyhow::Result<_>>()?;
    let (steps, placed) = per_trial.iter().fold((0, 0), |(a, b), (_, s, p)| (a + s, b + p));
    let views: Vec<ViewData> = per_trial.into_iter().flat_map(|(v, _, _)| v).collect();
    let count = |fam: u8| {
        let of = views.iter().flat_map(|v| &v.grasps).filter(|g| g.2 == fam);
        let (n, held) = of.fold((0, 0), |(n, h), g| (n + 1, h + g.1 as usize));
        serde_json::json!({ "grasps": n, "held": held })
    };
    let summary = serde_json::json!({
        "suite": suite.name(), "trials": trials, "first": first, "seed": seed, "planner": kind.name(),
        "planner_seed": bench.options.seed, "perturb": perturb, "steps": steps, "placed": placed,
        "views": views.len(),
        "chosen_in_scene": count(3), "chosen_alone": count(4), "neighbours": count(5),
    });
    write(std::path::Path::new(out), &views, &summary)?;
    println!("{}", serde_json::to_string_pretty(&summary)?);
    Ok(())
}
