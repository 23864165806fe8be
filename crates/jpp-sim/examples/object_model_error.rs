//! How far the planner's object model, completed from one partial view,
//! lies from the true object: the benchmark's scenes observed as `jpp
//! bench` observes them, the model built as the planner builds it
//! (`SceneModel::build`: the seen cloud completed about the axis of its
//! seen side where that is round, else mirrored through the centre of its
//! box, filled down to its support), and its SDF read on a 4 mm grid over
//! the true object's shapes.
//!
//! Per object it prints, over the trials that move it: the share of the
//! true object's volume that the model leaves out (model distance > 4 mm:
//! outside the model by more than its voxel), the deepest such point (a
//! finger planned to brush the model there is that far inside the real
//! object), and the model's volume against the true one (its SDF < 0
//! over the grid around both, against the true shapes).
//!
//! ```sh
//! cargo run --release -p jpp-sim --example object_model_error -- unreachable-target 30 1,2,3,7,11,2026
//! ```
//!
//! Arguments: SUITE TRIALS SEEDS (comma-separated), then `mirror=0` to
//! measure the model without the mirrored back, `round=0` to mirror round
//! objects through their box's centre too (`SceneOptions::round_object`;
//! the last column counts the trials completed about a round fit),
//! `round_span=DEG` to complete seen sides up to DEG wide about their
//! axis (`SceneOptions::round_max_span`, 135° by default),
//! `carve=0` to keep the
//! mirrored points the pick camera saw through (no `object_camera`),
//! `shadow=1` to fill the object's self-shadow (`SceneOptions::fill_shadow`),
//! `place=1` to measure every place clutter object against the place SDF
//! instead (its model volume then counts the neighbours' solid and the
//! fills within 3 cm of the object too). With `place=1` it also prints
//! the place model's phantom: the solid it holds over the place table, up
//! to 30 cm above it, where no true object is within 4 mm (millilitres per
//! scene): the room a placement loses to the fills. `occlusion=T` sets
//! the depth of the solid behind seen surfaces
//! (`SceneOptions::occlusion_thickness`, metres).

use std::collections::BTreeMap;

use jpp_core::planner::{SceneModel, SceneOptions};
use jpp_sim::bench::{Suite, observe_seed, trial_scene};
use jpp_sim::bridge::observe;
use jpp_sim::object::{ObjectSpec, Primitive};
use jpp_sim::report::median;
use nalgebra::{Isometry3, Point3};
use rayon::prelude::*;

/// Grid step of the measurement (metres).
const STEP: f64 = 0.004;

/// One object's figures: its name, the share of its volume left out, the
/// deepest point left out (metres), the model's volume over the true one,
/// whether its back was completed about a round fit.
type Row = (String, f64, f64, f64, bool);

/// Whether `p` (object frame) lies inside the object's true shapes.
fn inside(object: &ObjectSpec, p: &Point3<f64>) -> bool {
    within(object, p, 0.0)
}

/// Whether `p` (object frame) lies inside the object's true shapes grown
/// by `r` (a box's faces, a cylinder's side and ends each moved out by `r`).
fn within(object: &ObjectSpec, p: &Point3<f64>, r: f64) -> bool {
    object.parts.iter().any(|part| {
        let q = part.pose.iso().inverse_transform_point(p);
        match part.shape {
            Primitive::Box { size } => (0..3).all(|a| q[a].abs() <= size[a] / 2.0 + r),
            Primitive::Cylinder { radius, length } => q.x.hypot(q.y) <= radius + r && q.z.abs() <= length / 2.0 + r,
            Primitive::Sphere { radius } => q.coords.norm() <= radius + r,
            Primitive::Capsule { radius, length } => {
                let z = q.z.clamp(-length / 2.0, length / 2.0);
                (q.coords - nalgebra::Vector3::new(0.0, 0.0, z)).norm() <= radius + r
            }
        }
    })
}

/// The place model's phantom (millilitres): the solid the SDF holds over
/// the place table's footprint, from one step above its top to 30 cm,
/// where no true place object is within one step, on a grid of two steps.
fn phantom(scene: &jpp_sim::scene::Scene, table: &jpp_core::planner::Table, sdf: &jpp_core::sdf::Sdf) -> f64 {
    let step = 2.0 * STEP;
    let objects: Vec<_> =
        scene.objects.iter().filter(|o| o.table == "place").map(|o| (&o.object, o.pose.iso())).collect();
    let n = |lo: f64, hi: f64| ((hi - lo) / step).floor() as usize;
    let mut count = 0usize;
    for ix in 0..=n(table.min[0], table.max[0]) {
        for iy in 0..=n(table.min[1], table.max[1]) {
            for iz in 0..=n(0.0, 0.3 - STEP) {
                let p = Point3::new(
                    table.min[0] + step * ix as f64,
                    table.min[1] + step * iy as f64,
                    table.z + STEP + step * iz as f64,
                );
                if sdf.field().sample(&p).distance < 0.0
                    && !objects.iter().any(|(o, pose)| within(o, &pose.inverse_transform_point(&p), STEP))
                {
                    count += 1;
                }
            }
        }
    }
    count as f64 * step.powi(3) * 1e6
}

/// One object's figures against an SDF over its grid: (volume left out,
/// deepest left out, the SDF's solid volume over the grid / the true volume).
fn grid_error(object: &ObjectSpec, pose: &Isometry3<f64>, sdf: &jpp_core::sdf::Sdf) -> (f64, f64, f64) {
    let (lo, hi) = object.local_aabb();
    let pad = 0.03;
    let n = |a: usize| ((hi[a] - lo[a] + 2.0 * pad) / STEP).ceil() as usize;
    let (mut true_n, mut left_out, mut deepest, mut model_n) = (0usize, 0usize, 0f64, 0usize);
    for ix in 0..=n(0) {
        for iy in 0..=n(1) {
            for iz in 0..=n(2) {
                let local = Point3::new(
                    lo.x - pad + STEP * ix as f64,
                    lo.y - pad + STEP * iy as f64,
                    lo.z - pad + STEP * iz as f64,
                );
                let d = sdf.field().sample(&(pose * local)).distance;
                if d < 0.0 {
                    model_n += 1;
                }
                if inside(object, &local) {
                    true_n += 1;
                    if d > STEP {
                        left_out += 1;
                        deepest = deepest.max(d);
                    }
                }
            }
        }
    }
    let t = true_n.max(1) as f64;
    (left_out as f64 / t, deepest, model_n as f64 / t)
}

/// One trial's rows: the object to move against its model, or with
/// `place` every place clutter object against the place SDF, and then
/// the place SDF's phantom (0 without `place`).
fn measure(
    suite: Suite,
    k: usize,
    seed: u64,
    opts: &SceneOptions,
    carve: bool,
    place: bool,
) -> anyhow::Result<(Vec<Row>, f64)> {
    let (scene, steps) = trial_scene(suite, k, seed)?;
    let (id, _) = steps.first().ok_or_else(|| anyhow::anyhow!("trial {k} has no steps"))?;
    let i = scene.object_index(id).ok_or_else(|| anyhow::anyhow!("no object {id}"))?;
    let mut clouds = observe(&scene, id, "place", observe_seed(seed, k, 0))?;
    if !carve {
        clouds.object_camera = None;
    }
    let model = SceneModel::build(&clouds, opts)?;
    let (sdf, which): (_, Vec<usize>) = if place {
        let sdf = model.place_sdf.as_ref().ok_or_else(|| anyhow::anyhow!("trial {k}: no place SDF"))?;
        (sdf, (0..scene.objects.len()).filter(|&j| scene.objects[j].table == "place").collect())
    } else {
        (model.object_sdf.as_ref().ok_or_else(|| anyhow::anyhow!("trial {k}: no object SDF"))?, vec![i])
    };
    let rows = which
        .into_iter()
        .map(|j| {
            let o = &scene.objects[j];
            let (out, deep, volume) = grid_error(&o.object, &o.pose.iso(), sdf);
            (o.object.name.clone(), out, deep, volume, !place && model.object.round.is_some())
        })
        .collect();
    Ok((rows, if place { phantom(&scene, &model.table, sdf) } else { 0.0 }))
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [suite, trials, seeds, rest @ ..] = args.as_slice() else {
        anyhow::bail!(
            "usage: object_model_error SUITE TRIALS SEEDS [mirror=0|1] [round=0|1] [round_span=DEG] [carve=0|1] [shadow=0|1] [place=0|1] [occlusion=T]"
        );
    };
    let suite = Suite::parse(suite)?;
    let trials: usize = trials.parse()?;
    let seeds: Vec<u64> = seeds.split(',').map(str::parse).collect::<Result<_, _>>()?;
    let mut opts = SceneOptions::default();
    let (mut carve, mut place) = (true, false);
    for kv in rest {
        match kv.split_once('=') {
            Some(("mirror", v)) => opts.mirror_object = v != "0",
            Some(("round", v)) => opts.round_object = v != "0",
            Some(("round_span", v)) => opts.round_max_span = v.parse::<f64>()?.to_radians(),
            Some(("carve", v)) => carve = v != "0",
            Some(("shadow", v)) => opts.fill_shadow = v != "0",
            Some(("place", v)) => place = v != "0",
            Some(("occlusion", v)) => opts.occlusion_thickness = v.parse()?,
            _ => anyhow::bail!("unknown setting {kv}"),
        }
    }
    let runs: Vec<(u64, usize)> = seeds.iter().flat_map(|&s| (0..trials).map(move |k| (s, k))).collect();
    let per_trial: Vec<(Vec<Row>, f64)> =
        runs.par_iter().map(|&(s, k)| measure(suite, k, s, &opts, carve, place)).collect::<anyhow::Result<_>>()?;
    let phantoms: Vec<f64> = per_trial.iter().map(|t| t.1).collect();
    let rows: Vec<Row> = per_trial.into_iter().flat_map(|t| t.0).collect();
    let mut by: BTreeMap<&str, Vec<&Row>> = BTreeMap::new();
    for r in &rows {
        by.entry(r.0.as_str()).or_default().push(r);
    }
    println!(
        "| object | trials | volume left out (mean) | deepest left out (median, max) | model volume / true (mean) | round fits |"
    );
    println!("|---|---|---|---|---|---|");
    let line = |name: &str, v: &[&Row]| {
        let m = v.len() as f64;
        let deep: Vec<f64> = v.iter().map(|r| r.2).collect();
        let deepest = deep.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        println!(
            "| {name} | {} | {:.1} % | {:.1} cm, {:.1} cm | {:.2} | {} |",
            v.len(),
            100.0 * v.iter().map(|r| r.1).sum::<f64>() / m,
            100.0 * median(&deep),
            100.0 * deepest,
            v.iter().map(|r| r.3).sum::<f64>() / m,
            v.iter().filter(|r| r.4).count()
        );
    };
    for (name, v) in &by {
        line(name, v);
    }
    line("all", &rows.iter().collect::<Vec<_>>());
    if place {
        println!(
            "\nplace model's phantom (solid where no true object is, over the place table): mean {:.0} ml per scene, median {:.0}, max {:.0}, over {} scenes",
            phantoms.iter().sum::<f64>() / phantoms.len().max(1) as f64,
            median(&phantoms),
            phantoms.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            phantoms.len()
        );
    }
    Ok(())
}
