//! The grasp data set: partial views of library objects from random
//! cameras, voxelised in their object frame (`jpp_core::grasp`), and
//! grasps in that frame labelled by simulated close-lift-shake.
//!
//! Grasps per view: 40 % top grasps (straight down over the cloud's
//! centroid ± 1.5 cm, pinching across the cloud's narrow horizontal axis
//! ± 0.3 rad for half of them and at any yaw for the rest, fingertips
//! 2–10 cm below the cloud's top), 40 % side grasps (horizontal, random
//! azimuth, at 20–90 % of the cloud's height but at least 7 cm up, where
//! the 6 cm palm clears the table; palm face from 2 cm inside to 4 cm
//! outside the cloud's extent in that direction), 20 % uniform (random orientation, palm face 0–5 cm back
//! from a random cloud point along the approach axis). Preshape 0 for 70 %,
//! else uniform in [0, π/2].
//!
//! Files (`write`): `voxels.npy` u8 `[V, 32, 32, 32]`; `extents.npy` f32
//! `[V, 3]` (the cloud's box in its frame); `grasps.npy` f32 `[N, 10]`
//! (`GraspConfig` vectors); `labels.npy` u8 `[N]`; `grasp_view.npy` u32
//! `[N]`; `family.npy` u8 `[N]` (0 top, 1 side, 2 uniform); `views.json`
//! (object name and split, camera, point count per view); `summary.json`.

use std::f64::consts::{FRAC_PI_2, PI, TAU};
use std::io::BufWriter;

use npyz::WriterBuilder;
use std::path::Path;

use jpp_core::grasp::{GRID_SIDE, GraspConfig, ObjectFrame, VOXELS, voxelize_in};
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::camera::{Camera, render};
use crate::exec::{Grasp, LabelApproach, LabelOptions, grasp_scene, label_grasp};
use crate::grasps::{HandReach, side_grasp, top_grasp};
use crate::hand::HandModel;
use crate::object::{ObjectSpec, Split};
use crate::pose::Pose;
use crate::world::SimParams;
use crate::{Error, Result};

/// What to generate.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct DatasetConfig {
    /// Seed: the same seed gives the same data.
    pub seed: u64,
    /// Views per object.
    pub views_per_object: usize,
    /// Grasps per view.
    pub grasps_per_view: usize,
    /// Camera image size (the field of view is 45° vertical).
    pub image: [usize; 2],
    /// How each labelled grasp's approach ends.
    #[serde(default)]
    pub approach: LabelApproach,
    /// The physics the grasps are labelled in.
    #[serde(default)]
    pub params: SimParams,
}

impl Default for DatasetConfig {
    fn default() -> Self {
        Self {
            seed: 0,
            views_per_object: 4,
            grasps_per_view: 32,
            image: [200, 150],
            approach: LabelApproach::default(),
            params: SimParams::default(),
        }
    }
}

/// One rendered view.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ViewRecord {
    /// Library name of the object.
    pub object: String,
    /// Its split.
    pub split: Split,
    /// The camera.
    pub camera: Camera,
    /// Points in the object's cloud.
    pub points: usize,
}

/// One view's data.
pub struct ViewData {
    /// The view.
    pub record: ViewRecord,
    /// 32³ occupancy (0/1).
    pub voxels: Vec<u8>,
    /// The cloud's box in its frame.
    pub extent: [f32; 3],
    /// Grasps (configuration vectors), labels and families.
    pub grasps: Vec<([f32; 10], bool, u8)>,
}

/// Samples `n` world grasps of the object whose cloud is `cloud`, with
/// `frame` its object frame.
pub fn sample_grasps(
    reach: &HandReach,
    cloud: &[Point3<f64>],
    frame: &ObjectFrame,
    rng: &mut Xoshiro256PlusPlus,
    n: usize,
) -> Vec<(Grasp, u8)> {
    let c = cloud.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / cloud.len() as f64;
    let top = cloud.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
    let bottom = cloud.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
    // The horizontal axis across the cloud's spread (the object frame's y).
    let narrow = {
        let y = frame.pose.rotation * Vector3::y();
        y.y.atan2(y.x)
    };
    (0..n)
        .map(|_| {
            let preshape = if rng.random::<f64>() < 0.7 { 0.0 } else { rng.random_range(0.0..FRAC_PI_2) };
            let u: f64 = rng.random();
            if u < 0.4 {
                let xy = [c.x + rng.random_range(-0.015..0.015), c.y + rng.random_range(-0.015..0.015)];
                // Half across the cloud's narrow horizontal axis (± 0.3 rad), half any yaw.
                let yaw =
                    if rng.random::<bool>() { narrow + rng.random_range(-0.3..0.3) } else { rng.random_range(0.0..PI) };
                let g = top_grasp(reach, xy, top, yaw, rng.random_range(0.02..0.10), preshape);
                (g, 0)
            } else if u < 0.8 {
                let az: f64 = rng.random_range(0.0..TAU);
                let dir = Vector3::new(az.cos(), az.sin(), 0.0);
                let extent = cloud.iter().map(|p| (p.coords - c).dot(&dir)).fold(0.0, f64::max);
                // Heights the palm (radius 6 cm) can reach above the table.
                let lo = (bottom + 0.2 * (top - bottom)).max(bottom + 0.07);
                let z = rng.random_range(lo..lo.max(bottom + 0.9 * (top - bottom)) + 1e-6);
                let standoff = extent + rng.random_range(-0.02..0.04);
                (side_grasp(reach, [c.x, c.y], z, az, standoff.max(0.0), preshape), 1)
            } else {
                let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    normal(rng),
                    normal(rng),
                    normal(rng),
                    normal(rng),
                ));
                let approach = q * Vector3::x();
                let p = cloud[rng.random_range(0..cloud.len())];
                let back = reach.palm_face + rng.random_range(0.0..0.05);
                let x = Isometry3::from_parts((p.coords - approach * back).into(), q);
                (Grasp { palm: Pose::from_iso(&x), preshape }, 2)
            }
        })
        .collect()
}

fn normal(rng: &mut Xoshiro256PlusPlus) -> f64 {
    // Box–Muller; enough for a uniform rotation from a normalised 4-vector.
    let (u1, u2): (f64, f64) = (rng.random::<f64>().max(1e-300), rng.random());
    (-2.0 * u1.ln()).sqrt() * (TAU * u2).cos()
}

/// A random view of an object standing alone: the object upright at the
/// origin at a random yaw, and a camera at a random azimuth, elevation
/// 25–70° and distance 0.45–0.8 m looking at its middle (45° vertical
/// field of view, `image` pixels).
pub fn random_view(object: &ObjectSpec, rng: &mut Xoshiro256PlusPlus, image: [usize; 2]) -> (Pose, Camera) {
    let yaw = rng.random_range(-PI..PI);
    let pose = Pose::from_iso(&Isometry3::new(Vector3::zeros(), Vector3::z() * yaw));
    let h = object.height();
    let (az, el, d) =
        (rng.random_range(0.0..TAU), rng.random_range(25f64..70.0).to_radians(), rng.random_range(0.45..0.8));
    let eye = [d * el.cos() * az.cos(), d * el.cos() * az.sin(), h / 2.0 + d * el.sin()];
    (pose, Camera::looking_at(eye, [0.0, 0.0, h / 2.0], image[0], image[1], 45.0))
}

/// One view ([`random_view`]), its cloud voxelised, `n` grasps labelled.
pub fn make_view(hand: &HandModel, object: &ObjectSpec, cfg: &DatasetConfig, seed: u64) -> Result<Option<ViewData>> {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let (pose, camera) = random_view(object, &mut rng, cfg.image);
    let scene = grasp_scene(object, &pose);
    let frame_render = render(&scene, &camera, rng.random())?;
    let cloud = frame_render.object_cloud(0);
    let Ok(frame) = ObjectFrame::from_cloud(&cloud) else { return Ok(None) };
    let grid = voxelize_in(&cloud, &frame);
    let reach = HandReach::of(hand);
    let grasps = sample_grasps(&reach, &cloud, &frame, &mut rng, cfg.grasps_per_view);
    let mut out = Vec::with_capacity(grasps.len());
    for (g, family) in grasps {
        let opts = LabelOptions {
            seed: rng.random(),
            approach: cfg.approach,
            params: cfg.params.clone(),
            ..LabelOptions::default()
        };
        let label = label_grasp(hand, object, &pose, &g, &opts)?;
        let v = GraspConfig::from_world(&frame, &g.palm.iso(), g.preshape).to_vector();
        out.push((v.map(|x| x as f32), label.success, family));
    }
    Ok(Some(ViewData {
        record: ViewRecord { object: object.name.clone(), split: object.split(), camera, points: cloud.len() },
        voxels: grid.occupancy.iter().map(|&v| v as u8).collect(),
        extent: [frame.extent.x as f32, frame.extent.y as f32, frame.extent.z as f32],
        grasps: out,
    }))
}

/// Generates every view of `objects` in parallel (rayon), in a fixed
/// order: the result does not depend on the number of threads.
pub fn generate(hand: &HandModel, objects: &[ObjectSpec], cfg: &DatasetConfig) -> Result<Vec<ViewData>> {
    let jobs: Vec<(usize, usize)> =
        (0..objects.len()).flat_map(|o| (0..cfg.views_per_object).map(move |v| (o, v))).collect();
    let views: Vec<Option<ViewData>> = jobs
        .par_iter()
        .map(|&(o, v)| {
            let seed = cfg.seed ^ ((o as u64) << 32 | v as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15);
            make_view(hand, &objects[o], cfg, seed)
        })
        .collect::<Result<_>>()?;
    Ok(views.into_iter().flatten().collect())
}

/// The data set's `summary.json`: its configuration and split, what it
/// holds (views, grasps, successes by family), and what the labels and
/// inputs depend on beyond the seed: every labelling setting (the
/// physics, the executor's thresholds, the palm noise; each grasp's noise
/// seed is drawn from `config.seed`) and the voxel grid. A data set made
/// after the simulator changed says so, and the trainer copies the grid
/// into `grasp_prior.json`, which the planner checks at load.
pub fn summary(
    cfg: &DatasetConfig,
    split: Split,
    objects: usize,
    views: &[ViewData],
    seconds: f64,
) -> serde_json::Value {
    let mut by_family = [[0usize; 2]; 3];
    for (_, ok, f) in views.iter().flat_map(|v| v.grasps.iter()) {
        let f = usize::from(*f);
        by_family[f][0] += 1;
        by_family[f][1] += usize::from(*ok);
    }
    let labelling = LabelOptions { approach: cfg.approach, params: cfg.params.clone(), ..LabelOptions::default() };
    let mut labelling = serde_json::to_value(labelling).unwrap_or(serde_json::Value::Null);
    if let Some(o) = labelling.as_object_mut() {
        o.remove("seed");
    }
    serde_json::json!({
        "config": cfg, "split": split, "objects": objects, "views": views.len(),
        "grasps": by_family.iter().map(|f| f[0]).sum::<usize>(),
        "successes": by_family.iter().map(|f| f[1]).sum::<usize>(),
        "by_family": {"top": by_family[0], "side": by_family[1], "uniform": by_family[2]},
        "labelling": labelling,
        "grid": {"cells": VOXELS, "side_m": GRID_SIDE},
        "seconds": seconds,
    })
}

fn npy<T: npyz::AutoSerialize + Copy>(dir: &Path, name: &str, shape: &[u64], data: &[T]) -> Result<()> {
    let path = dir.join(name);
    let io = |e: std::io::Error| Error::Io(format!("{}: {e}", path.display()));
    let file = std::fs::File::create(&path).map_err(io)?;
    let mut w = npyz::WriteOptions::<T>::new()
        .default_dtype()
        .shape(shape)
        .writer(BufWriter::new(file))
        .begin_nd()
        .map_err(io)?;
    w.extend(data.iter().copied()).map_err(io)?;
    w.finish().map_err(io)
}

/// Writes the data set's files into `dir` (see the module docs).
pub fn write(dir: &Path, views: &[ViewData], summary: &serde_json::Value) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::Io(format!("{}: {e}", dir.display())))?;
    let v = views.len() as u64;
    let vox: Vec<u8> = views.iter().flat_map(|w| w.voxels.iter().copied()).collect();
    npy(dir, "voxels.npy", &[v, 32, 32, 32], &vox)?;
    let ext: Vec<f32> = views.iter().flat_map(|w| w.extent).collect();
    npy(dir, "extents.npy", &[v, 3], &ext)?;
    let n = views.iter().map(|w| w.grasps.len()).sum::<usize>() as u64;
    let g: Vec<f32> = views.iter().flat_map(|w| w.grasps.iter().flat_map(|(c, _, _)| *c)).collect();
    npy(dir, "grasps.npy", &[n, 10], &g)?;
    let labels: Vec<u8> = views.iter().flat_map(|w| w.grasps.iter().map(|(_, l, _)| *l as u8)).collect();
    npy(dir, "labels.npy", &[n], &labels)?;
    let fam: Vec<u8> = views.iter().flat_map(|w| w.grasps.iter().map(|(_, _, f)| *f)).collect();
    npy(dir, "family.npy", &[n], &fam)?;
    let gv: Vec<u32> = views.iter().enumerate().flat_map(|(i, w)| w.grasps.iter().map(move |_| i as u32)).collect();
    npy(dir, "grasp_view.npy", &[n], &gv)?;
    let records: Vec<&ViewRecord> = views.iter().map(|w| &w.record).collect();
    let write_json = |name: &str, value: String| {
        std::fs::write(dir.join(name), value).map_err(|e| Error::Io(format!("{name}: {e}")))
    };
    write_json("views.json", serde_json::to_string(&records).map_err(|e| Error::Json(e.to_string()))?)?;
    write_json("summary.json", serde_json::to_string_pretty(summary).map_err(|e| Error::Json(e.to_string()))?)
}
