//! `jpp grasp`: the grasp networks on an object's partial-view cloud —
//! sample the MDN prior, score every sample with the classifier, print
//! the best as JSON (palm pose in the cloud's frame as `{position,
//! orientation: [x, y, z, w]}` — jpp-sim's pose layout — preshape,
//! probability) with the prior's modes.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use jpp_core::grasp::{GraspConfig, GraspModel, voxelize};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use serde_json::json;

use crate::cloud_io::read_cloud;

/// Arguments of `jpp grasp`.
#[derive(Debug, Clone, Args)]
pub struct GraspArgs {
    /// The object's cloud (PLY or NPY, world frame, metres).
    #[arg(long)]
    pub object_cloud: PathBuf,
    /// Prior samples to score.
    #[arg(long, default_value_t = 256)]
    pub samples: usize,
    /// Grasps to print.
    #[arg(long, default_value_t = 5)]
    pub top: usize,
    /// Seed of the prior samples.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Directory of the networks (default: the bundled models/).
    #[arg(long)]
    pub models: Option<PathBuf>,
}

fn pose_json(x: &nalgebra::Isometry3<f64>) -> serde_json::Value {
    let q = x.rotation.coords;
    // jpp-sim's pose layout, so a grasp can be fed to `jpp-sim label`.
    json!({"position": [x.translation.x, x.translation.y, x.translation.z], "orientation": [q.x, q.y, q.z, q.w]})
}

/// Runs `jpp grasp`.
pub fn run(args: &GraspArgs) -> Result<String> {
    if args.samples == 0 || args.samples > 100_000 {
        bail!("--samples must be 1 to 100000");
    }
    let model = match &args.models {
        Some(dir) => GraspModel::load(dir)?,
        None => GraspModel::bundled()?,
    };
    let cloud = read_cloud(&args.object_cloud)?;
    let grid = voxelize(&cloud).with_context(|| format!("object cloud {}", args.object_cloud.display()))?;
    let non_finite = cloud.iter().filter(|p| !p.coords.iter().all(|c| c.is_finite())).count();
    if grid.outside > 0 {
        // (The grasps are rated on the points inside alone.)
        eprintln!(
            "warning: {} of {} points fall outside the object's voxel grid and are not used (a cloud in \
             millimetres, or more than the object?)",
            grid.outside,
            cloud.len()
        );
    }
    let enc = model.encode(&grid)?;
    let prior = model.prior(&enc)?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(args.seed);
    // The bundled hand's preshape range (reflex_preshape in the URDF).
    let candidates = prior.sample_grasps(&mut rng, args.samples, [0.0, std::f64::consts::FRAC_PI_2]);
    let xs: Vec<_> = candidates.iter().map(GraspConfig::to_vector).collect();
    let scores = model.head(&enc, &xs)?;
    let mut ranked: Vec<(f64, GraspConfig)> = scores.iter().map(|s| s.probability()).zip(candidates).collect();
    ranked.sort_by(|a, b| b.0.total_cmp(&a.0));
    let grasps: Vec<serde_json::Value> = ranked
        .iter()
        .take(args.top)
        .map(|(p, g)| {
            json!({"probability": p, "palm": pose_json(&g.palm_world(&grid.frame)),
                   "preshape": g.preshape, "config": g.to_vector()})
        })
        .collect();
    let modes: Vec<serde_json::Value> = prior
        .modes()
        .iter()
        .filter_map(|(w, x)| {
            let g = GraspConfig::from_vector(x).ok()?;
            let preshape = g.preshape.clamp(0.0, std::f64::consts::FRAC_PI_2);
            Some(json!({"weight": w, "palm": pose_json(&g.palm_world(&grid.frame)), "preshape": preshape}))
        })
        .collect();
    Ok(json!({
        "object_frame": pose_json(&grid.frame.pose),
        "points": grid.inside,
        "points_outside": grid.outside,
        "points_non_finite": non_finite,
        "samples": args.samples,
        "grasps": grasps,
        "prior_modes": modes,
    })
    .to_string())
}
