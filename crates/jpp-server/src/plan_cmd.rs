//! `jpp plan` and `jpp demo`: one plan from cloud files, printed as JSON
//! (see [`jpp_core::planner::Plan::to_json`]), with an optional top-view
//! picture.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use clap::Args;
use jpp_core::grasp::GraspModel;
use jpp_core::planner::{HandArm, Plan, Planner, PlannerKind, PlannerOptions, RobotLinks, Scene, Table, Task};
use jpp_core::robot::RobotModel;
use nalgebra::{Isometry3, Point3, Vector3};

use crate::cloud_io::read_cloud;

/// Arguments of `jpp plan`.
#[derive(Debug, Clone, Args)]
pub struct PlanArgs {
    /// The object to pick, segmented (PLY or NPY, world frame, metres).
    #[arg(long)]
    pub object_cloud: PathBuf,
    /// The place scene (the table may be in it).
    #[arg(long)]
    pub place_cloud: PathBuf,
    /// The clutter around the object at the pick, without the object.
    #[arg(long)]
    pub grasp_cloud: Option<PathBuf>,
    /// The place table: X0,Y0,X1,Y1,Z (footprint corners and top height, metres).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub table: Vec<f64>,
    /// The task: `target:X,Y,Z,YAW`, `pack`, `stack:X,Y` or `inline:X,Y,ANGLE`.
    #[arg(long)]
    pub task: String,
    /// `joint`, `sequential` or `sampling`.
    #[arg(long, default_value = "joint")]
    pub planner: String,
    /// Robot URDF (default: the bundled iiwa 7 + hand; link names as the bundled one's).
    #[arg(long)]
    pub robot: Option<PathBuf>,
    /// Robot base pose X,Y,Z,YAW in the world (default: the origin).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub base: Option<Vec<f64>>,
    /// Seed of every random choice.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Also write the plan JSON here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write a top view of the plan (PNG) here.
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Directory of the grasp networks (default: the bundled models/).
    #[arg(long)]
    pub models: Option<PathBuf>,
}

/// Parses a task spec (see [`PlanArgs::task`]).
pub fn parse_task(spec: &str) -> Result<Task> {
    let (kind, rest) = spec.split_once(':').unwrap_or((spec, ""));
    let nums = |n: usize| -> Result<Vec<f64>> {
        // (An empty field, `1,,2`, is an error, not skipped; `pack` has none.)
        let v: Vec<f64> = if rest.trim().is_empty() {
            vec![]
        } else {
            rest.split(',')
                .map(|s| s.trim().parse::<f64>().with_context(|| format!("task {spec:?}: {s:?} is not a number")))
                .collect::<Result<_>>()?
        };
        if v.len() != n {
            bail!("task {spec:?}: {kind} takes {n} finite numbers, got {}", v.len());
        }
        if let Some(x) = v.iter().find(|x| !x.is_finite()) {
            bail!("task {spec:?}: {kind} takes {n} finite numbers, got {x}");
        }
        Ok(v)
    };
    Ok(match kind {
        "target" => {
            let v = nums(4)?;
            Task::Target { position: Point3::new(v[0], v[1], v[2]), yaw: v[3], yaw_weight: 0.01 }
        }
        "pack" => {
            nums(0)?;
            Task::Pack
        }
        "stack" => {
            let v = nums(2)?;
            Task::Stack { xy: [v[0], v[1]] }
        }
        "inline" => {
            let v = nums(3)?;
            Task::Inline { point: [v[0], v[1]], angle: v[2] }
        }
        _ => bail!("unknown task {kind:?}: expected target:X,Y,Z,YAW, pack, stack:X,Y or inline:X,Y,ANGLE"),
    })
}

fn repo_path(rel: &str) -> PathBuf {
    let here = PathBuf::from(rel);
    if here.exists() { here } else { PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..").join(rel) }
}

fn base_pose(v: &Option<Vec<f64>>) -> Result<Isometry3<f64>> {
    match v {
        None => Ok(Isometry3::identity()),
        Some(v) if v.len() == 4 && v.iter().all(|x| x.is_finite()) => {
            Ok(Isometry3::new(Vector3::new(v[0], v[1], v[2]), Vector3::z() * v[3]))
        }
        Some(v) if v.len() == 4 => bail!("--base takes X,Y,Z,YAW (4 finite numbers), got {v:?}"),
        Some(v) => bail!("--base takes X,Y,Z,YAW (4 finite numbers), got {}", v.len()),
    }
}

/// Runs `jpp plan`; returns the plan JSON (also when planning failed: see its status).
pub fn run(args: &PlanArgs) -> Result<(Plan, String)> {
    if args.table.len() != 5 {
        bail!("--table takes X0,Y0,X1,Y1,Z (5 numbers), got {}", args.table.len());
    }
    let t = &args.table;
    let table = Table { min: [t[0], t[1]], max: [t[2], t[3]], z: t[4] };
    table.validate()?;
    let task = parse_task(&args.task)?;
    let kind: PlannerKind = args.planner.parse().map_err(anyhow::Error::msg)?;
    let read = |p: &Path| read_cloud(p).with_context(|| format!("cloud {}", p.display()));
    let scene = Scene {
        grasp: args.grasp_cloud.as_deref().map(read).transpose()?,
        ..Scene::new(read(&args.object_cloud)?, read(&args.place_cloud)?, table)
    };
    let model = match &args.robot {
        Some(urdf) => RobotModel::from_urdf_file(urdf, &[]).with_context(|| format!("robot {}", urdf.display()))?,
        None => RobotModel::bundled()?,
    };
    let robot = HandArm::new(&model, &RobotLinks::default(), base_pose(&args.base)?)?;
    let models = match &args.models {
        Some(dir) => GraspModel::load(dir)?,
        None => GraspModel::bundled()?,
    };
    let planner = Planner::new(robot, Arc::new(models));
    let opts = PlannerOptions { seed: args.seed, ..PlannerOptions::default() };
    let plan = planner.plan(&scene, &task, kind, &opts)?;
    let text = serde_json::to_string_pretty(&plan.to_json())?;
    // Both outputs, or neither (crate::staged).
    let mut files = crate::staged::Staged::default();
    if let Some(out) = &args.out {
        std::fs::write(files.path(out)?, &text).with_context(|| format!("cannot write {}", out.display()))?;
    }
    if let Some(png) = &args.png {
        crate::plan_png::write(&files.path(png)?, &scene, &plan, planner.robot())
            .with_context(|| format!("writing {}", png.display()))?;
    }
    files.commit()?;
    Ok((plan, text))
}

/// Arguments of `jpp demo`.
#[derive(Debug, Clone, Args)]
pub struct DemoArgs {
    /// Directory for `plan.json` and `plan.png`.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// `joint`, `sequential` or `sampling`.
    #[arg(long, default_value = "joint")]
    pub planner: String,
}

/// The bundled demo scene: clouds rendered by jpp-sim from
/// `assets/scenes/pick_place/scene.json` (see `planning.json` beside them).
pub const DEMO_DIR: &str = "assets/scenes/pick_place";

/// Runs `jpp demo`: plans the bundled scene; returns a one-line summary.
pub fn demo(args: &DemoArgs) -> Result<String> {
    let dir = repo_path(DEMO_DIR);
    let spec_path = dir.join("planning.json");
    let spec: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&spec_path).with_context(|| format!("cannot read {}", spec_path.display()))?,
    )
    .with_context(|| format!("{} is not JSON", spec_path.display()))?;
    let table: Vec<f64> = spec["table"]
        .as_array()
        .and_then(|a| a.iter().map(|v| v.as_f64()).collect())
        .with_context(|| format!("{}: 'table' must be 5 numbers", spec_path.display()))?;
    let task = spec["task"].as_str().with_context(|| format!("{}: 'task' must be a string", spec_path.display()))?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let plan_args = PlanArgs {
        object_cloud: dir.join("object.ply"),
        place_cloud: dir.join("place.ply"),
        grasp_cloud: Some(dir.join("grasp.ply")),
        table,
        task: task.to_string(),
        planner: args.planner.clone(),
        robot: None,
        base: None,
        seed: 0,
        out: Some(args.out.join("plan.json")),
        png: Some(args.out.join("plan.png")),
        models: None,
    };
    let (plan, _) = run(&plan_args)?;
    let t = plan.timings;
    Ok(format!(
        "jpp demo: {} plan {} in {:.3} s (SDF {:.3}, priors {:.3}, solve {:.3}, motion {:.3}); \
         grasp probability {:.2}, place likelihood {:.2}{}; wrote {}/plan.json and plan.png",
        plan.planner.name(),
        plan.status.name(),
        t.total,
        t.sdf,
        t.priors,
        t.solve,
        t.motion,
        plan.grasp_probability,
        plan.place_likelihood,
        if plan.reason.is_empty() { String::new() } else { format!(" ({})", plan.reason) },
        args.out.display()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn task_specs_parse_and_empty_fields_are_errors() {
        assert!(matches!(parse_task("target:0.5,0.3,0.09,0").unwrap(), Task::Target { .. }));
        assert!(matches!(parse_task("pack").unwrap(), Task::Pack));
        assert!(matches!(parse_task("stack: 0.4 , 0.3").unwrap(), Task::Stack { xy } if xy == [0.4, 0.3]));
        // `1,,2` read as (1, 2) before; a trailing comma likewise.
        for bad in ["target:0.5,,0.3,0.09,0", "stack:0.4,0.3,", "pack:1"] {
            assert!(parse_task(bad).is_err(), "{bad}");
        }
        let e = parse_task("target:0.5,,0.3,0.09").unwrap_err().to_string();
        assert!(e.contains("\"\" is not a number"), "{e}");
    }
}
