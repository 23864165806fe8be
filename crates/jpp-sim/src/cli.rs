//! The `jpp-sim` command line: JSON in, JSON out.
//!
//! - `jpp-sim objects [--split train|test]`: the object library;
//! - `jpp-sim scene --seed N [...] -o scene.json`: a generated scene;
//! - `jpp-sim render --scene scene.json --out DIR [--camera cam.json]`:
//!   depth images and PLY clouds (one view per table by default);
//! - `jpp-sim label REQUEST.json`: grasp outcomes;
//! - `jpp-sim dataset --out DIR [...]`: the grasp network's training data;
//! - `jpp-sim execute --scene scene.json --plan plan.json` (or `--jpp-plan`
//!   for a plan written by `jpp plan`): a plan's outcome.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::{Parser, Subcommand, ValueEnum};
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::arm::ArmModel;
use crate::camera::{Camera, Hit, render};
use crate::cloud::write_ply;
use crate::dataset::{self, DatasetConfig};
use crate::exec::{ExecPlan, Grasp, LabelApproach, LabelOptions, Thresholds, execute, label_grasp};
use crate::hand::HandModel;
use crate::object::{ObjectSpec, Split, standard_library};
use crate::pose::Pose;
use crate::scene::{Scene, SceneConfig, generate};
use crate::world::SimParams;

/// Command line of `jpp-sim`.
#[derive(Debug, Parser)]
#[command(
    name = "jpp-sim",
    version,
    about = "Physics stand-in for the robot: scenes, clouds, grasp labels, plan execution"
)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Train or test half of the library.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum SplitArg {
    /// Training objects.
    Train,
    /// Held-out objects.
    Test,
}

impl From<SplitArg> for Split {
    fn from(s: SplitArg) -> Self {
        match s {
            SplitArg::Train => Split::Train,
            SplitArg::Test => Split::Test,
        }
    }
}

/// How labelled approaches end (`--approach`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ApproachArg {
    /// At the grasp, stopped at the first touch (the shipped networks' labels).
    FirstTouch,
    /// As the executor runs a plan: past the grasp, stopped by force.
    Executed,
}

impl From<ApproachArg> for LabelApproach {
    fn from(a: ApproachArg) -> Self {
        match a {
            ApproachArg::FirstTouch => LabelApproach::FirstTouch,
            ApproachArg::Executed => LabelApproach::Executed,
        }
    }
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// List the object library as JSON lines.
    Objects {
        /// Only this half.
        #[arg(long, value_enum)]
        split: Option<SplitArg>,
    },
    /// Generate a pick-and-place scene.
    Scene {
        /// Seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Clutter objects on the place table.
        #[arg(long, default_value_t = 5)]
        place_clutter: usize,
        /// Clutter objects on the pick table.
        #[arg(long, default_value_t = 0)]
        pick_clutter: usize,
        /// Library half to draw from.
        #[arg(long, value_enum, default_value_t = SplitArg::Train)]
        split: SplitArg,
        /// Output file.
        #[arg(short, long)]
        out: PathBuf,
    },
    /// Render a scene's depth images and clouds.
    Render {
        /// Scene file.
        #[arg(long)]
        scene: PathBuf,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
        /// A camera file; by default one view per table.
        #[arg(long)]
        camera: Option<PathBuf>,
        /// Noise seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Label grasps by simulated close-and-lift (request file, or - for stdin).
    Label {
        /// Request JSON: {"object", "pose"?, "grasps", "options"?}.
        request: PathBuf,
    },
    /// Generate the grasp data set: views, voxel grids, labelled grasps.
    Dataset {
        /// Library half.
        #[arg(long, value_enum, default_value_t = SplitArg::Train)]
        split: SplitArg,
        /// Use the first N objects of the split (default: all).
        #[arg(long)]
        objects: Option<usize>,
        /// Views per object.
        #[arg(long, default_value_t = 4)]
        views: usize,
        /// Grasps per view.
        #[arg(long, default_value_t = 32)]
        grasps: usize,
        /// Seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// How each labelled approach ends.
        #[arg(long, value_enum, default_value_t = ApproachArg::FirstTouch)]
        approach: ApproachArg,
        /// Physics settings file (`SimParams` JSON; fields left out keep
        /// their defaults).
        #[arg(long)]
        params: Option<PathBuf>,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
    },
    /// Execute a plan in a scene.
    Execute {
        /// Scene file.
        #[arg(long)]
        scene: PathBuf,
        /// Plan file (jpp-sim's plan format).
        #[arg(long, required_unless_present = "jpp_plan", conflicts_with = "jpp_plan")]
        plan: Option<PathBuf>,
        /// A plan written by `jpp plan` / `jpp demo` instead.
        #[arg(long)]
        jpp_plan: Option<PathBuf>,
        /// The object the jpp plan moves (default: the scene's target).
        #[arg(long)]
        object: Option<String>,
        /// Thresholds file (defaults otherwise).
        #[arg(long)]
        thresholds: Option<PathBuf>,
        /// Physics settings file (`SimParams` JSON; fields left out keep
        /// their defaults).
        #[arg(long)]
        params: Option<PathBuf>,
    },
}

fn read(path: &Path) -> anyhow::Result<String> {
    if path == Path::new("-") {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut std::io::stdin(), &mut s).context("stdin")?;
        return Ok(s);
    }
    std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))
}

fn parse<T: serde::de::DeserializeOwned>(path: &Path, what: &str) -> anyhow::Result<T> {
    serde_json::from_str(&read(path)?).with_context(|| format!("{what} {}", path.display()))
}

/// The physics settings of `path` (a `SimParams` JSON, checked), or the
/// defaults.
fn sim_params(path: Option<&Path>) -> anyhow::Result<SimParams> {
    let Some(p) = path else { return Ok(SimParams::default()) };
    let params: SimParams = parse(p, "sim params")?;
    params.validate().with_context(|| p.display().to_string())?;
    Ok(params)
}

/// An object by library name or in full.
#[derive(Debug, Deserialize, Serialize)]
#[serde(untagged)]
pub enum ObjectRef {
    /// A name from the standard library.
    Name(String),
    /// A full object description.
    Spec(ObjectSpec),
}

/// A labelling request.
#[derive(Debug, Deserialize, Serialize)]
pub struct LabelRequest {
    /// The object.
    pub object: ObjectRef,
    /// Its pose (default: upright at the origin, table top at z = 0).
    #[serde(default)]
    pub pose: Pose,
    /// Grasps to label.
    pub grasps: Vec<Grasp>,
    /// Options (seed, noise, physics, thresholds).
    #[serde(default)]
    pub options: LabelOptions,
}

fn default_cameras(scene: &Scene) -> Vec<(String, Camera)> {
    scene
        .tables
        .iter()
        .map(|t| {
            let [x, y] = t.centre;
            // From the robot's side, above and behind the table's near edge.
            let eye = [x - 0.45, y * 0.6, t.height + 0.55];
            (t.name.clone(), Camera::looking_at(eye, [x, y, t.height], 320, 240, 55.0))
        })
        .collect()
}

/// Runs a command; returns what to print.
pub fn run(cli: &Cli) -> anyhow::Result<String> {
    match &cli.command {
        Command::Objects { split } => {
            let want: Option<Split> = split.map(Into::into);
            let lines: Vec<String> = standard_library()
                .iter()
                .filter(|o| want.is_none_or(|s| o.split() == s))
                .map(|o| {
                    let (lo, hi) = o.local_aabb();
                    json!({"name": o.name, "split": o.split(), "mass": o.mass, "friction": o.friction,
                           "size": [hi.x - lo.x, hi.y - lo.y, hi.z - lo.z]})
                    .to_string()
                })
                .collect();
            Ok(lines.join("\n"))
        }
        Command::Scene { seed, place_clutter, pick_clutter, split, out } => {
            let cfg = SceneConfig {
                seed: *seed,
                place_clutter: *place_clutter,
                pick_clutter: *pick_clutter,
                split: (*split).into(),
                ..SceneConfig::default()
            };
            let scene = generate(&cfg)?;
            std::fs::write(out, scene.to_json()).with_context(|| format!("cannot write {}", out.display()))?;
            Ok(json!({"scene": out, "objects": scene.objects.len(), "target": scene.target}).to_string())
        }
        Command::Render { scene, out, camera, seed } => {
            let scene = Scene::from_json(&read(scene)?).with_context(|| format!("scene {}", scene.display()))?;
            let cams = match camera {
                Some(p) => vec![("camera".to_string(), parse::<Camera>(p, "camera")?)],
                None => default_cameras(&scene),
            };
            let target = scene.target.as_deref().and_then(|t| scene.object_index(t));
            let mut views = Vec::new();
            for (name, cam) in cams {
                let dir = out.join(&name);
                std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
                let r = render(&scene, &cam, *seed)?;
                std::fs::write(dir.join("depth.png"), r.depth_png()?)?;
                std::fs::write(dir.join("camera.json"), serde_json::to_string_pretty(&cam)?)?;
                let env = r.environment_cloud(target);
                write_ply(&dir.join("environment.ply"), &env)?;
                let mut clouds = serde_json::Map::new();
                for (i, o) in scene.objects.iter().enumerate() {
                    let c = r.object_cloud(i);
                    if !c.is_empty() {
                        write_ply(&dir.join(format!("{}.ply", o.id)), &c)?;
                        clouds.insert(o.id.clone(), json!(c.len()));
                    }
                }
                let tables = r.hits.iter().filter(|h| matches!(h, Hit::Table(_))).count();
                views.push(json!({"view": name, "dir": dir, "environment_points": env.len(),
                                  "table_points": tables, "object_points": clouds}));
            }
            Ok(serde_json::to_string(&views)?)
        }
        Command::Label { request } => {
            let req: LabelRequest = parse(request, "label request")?;
            let object = match req.object {
                ObjectRef::Spec(s) => s,
                ObjectRef::Name(n) => standard_library()
                    .into_iter()
                    .find(|o| o.name == n)
                    .with_context(|| format!("no object {n:?} in the library (see `jpp-sim objects`)"))?,
            };
            object.validate().map_err(anyhow::Error::msg)?;
            if req.grasps.is_empty() {
                bail!("the request has no grasps");
            }
            let hand = HandModel::bundled()?;
            // Each grasp its own draw of the execution noise (one seed for
            // all would give them one shared palm error), as the data set's
            // labels have.
            let outcomes = req
                .grasps
                .iter()
                .enumerate()
                .map(|(i, g)| {
                    let seed = req.options.seed ^ (i as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
                    label_grasp(&hand, &object, &req.pose, g, &LabelOptions { seed, ..req.options.clone() })
                })
                .collect::<crate::Result<Vec<_>>>()?;
            Ok(serde_json::to_string(&outcomes)?)
        }
        Command::Dataset { split, objects, views, grasps, seed, approach, params, out } => {
            let split: Split = (*split).into();
            let mut lib = crate::object::in_split(&standard_library(), split);
            if let Some(n) = objects {
                if *n == 0 || *n > lib.len() {
                    bail!("--objects {n}: the {split:?} split has {} objects", lib.len());
                }
                lib.truncate(*n);
            }
            if *views == 0 || *grasps == 0 {
                bail!("--views and --grasps must be at least 1");
            }
            let cfg = DatasetConfig {
                seed: *seed,
                views_per_object: *views,
                grasps_per_view: *grasps,
                approach: (*approach).into(),
                params: sim_params(params.as_deref())?,
                ..DatasetConfig::default()
            };
            let t = std::time::Instant::now();
            let data = dataset::generate(&HandModel::bundled()?, &lib, &cfg)?;
            let summary = dataset::summary(&cfg, split, lib.len(), &data, t.elapsed().as_secs_f64());
            dataset::write(out, &data, &summary)?;
            Ok(summary.to_string())
        }
        Command::Execute { scene, plan, jpp_plan, object, thresholds, params } => {
            let scene = Scene::from_json(&read(scene)?).with_context(|| format!("scene {}", scene.display()))?;
            let plan: ExecPlan = match (plan, jpp_plan) {
                (Some(p), _) => parse(p, "plan")?,
                (None, Some(p)) => {
                    let json: serde_json::Value = parse(p, "jpp plan")?;
                    let object = object
                        .clone()
                        .or_else(|| scene.target.clone())
                        .context("--object is needed: the scene names no target")?;
                    crate::bridge::exec_plan_json(&json, &object)?
                }
                (None, None) => anyhow::bail!("--plan or --jpp-plan is needed"),
            };
            let th: Thresholds = match thresholds {
                Some(p) => parse(p, "thresholds")?,
                None => Thresholds::default(),
            };
            let params = sim_params(params.as_deref())?;
            let outcome = execute(&scene, &plan, &HandModel::bundled()?, &ArmModel::bundled()?, &params, &th)?;
            Ok(serde_json::to_string_pretty(&outcome)?)
        }
    }
}
