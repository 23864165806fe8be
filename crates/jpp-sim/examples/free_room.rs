//! How much room a trial's place table really has for the moved object:
//! a brute-force count over the true scene (no cameras, no SDF, no hand),
//! to tell a scene with no room from a planner that misses the room.
//!
//! The object stands upright as on the pick table, on a 1 cm grid over
//! the place table and at 24 turns about the vertical. A pose counts as
//! free when every corner of the object's base box lies inside the table
//! by the planner's default footprint margin (4 cm) and the object keeps the
//! clearance from every clutter object (parry distances between the true
//! shapes). For each clearance it prints the free poses and the one
//! nearest the `unreachable-target` corner (0.75, 0.6).
//!
//! ```sh
//! cargo run -p jpp-sim --example free_room -- unreachable-target 3 2026
//! ```
//!
//! Arguments: SUITE TRIAL SEED.

use std::f64::consts::PI;

use jpp_core::planner::PlannerOptions;
use jpp_sim::bench::{Suite, trial_scene};
use jpp_sim::scene::object_distance;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

/// The corner `unreachable-target` asks for.
const CORNER: [f64; 2] = [0.75, 0.6];

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [suite, trial, seed] = args.as_slice() else {
        anyhow::bail!("usage: free_room SUITE TRIAL SEED");
    };
    let (scene, steps) = trial_scene(Suite::parse(suite)?, trial.parse()?, seed.parse()?)?;
    let (id, _) = steps.first().ok_or_else(|| anyhow::anyhow!("trial has no steps"))?;
    let moved = scene.object_index(id).ok_or_else(|| anyhow::anyhow!("no object {id}"))?;
    let object = &scene.objects[moved].object;
    let table = scene.table("place").ok_or_else(|| anyhow::anyhow!("no place table"))?;
    let clutter: Vec<_> = scene.objects.iter().filter(|o| o.table == "place").collect();
    let margin = PlannerOptions::default().footprint_margin;
    let (lo, hi) = object.local_aabb();
    let base = [(lo.x, lo.y), (hi.x, lo.y), (lo.x, hi.y), (hi.x, hi.y)].map(|(x, y)| Point3::new(x, y, 0.0));
    let steps_of = |size: f64| (size / 0.01).round() as i32;
    // Each pose's smallest distance to the clutter, once.
    let mut poses: Vec<(f64, [f64; 3])> = Vec::new();
    for i in 0..=steps_of(table.size[0]) {
        for j in 0..=steps_of(table.size[1]) {
            let x = table.centre[0] - table.size[0] / 2.0 + 0.01 * i as f64;
            let y = table.centre[1] - table.size[1] / 2.0 + 0.01 * j as f64;
            for k in 0..24 {
                let yaw = k as f64 * PI / 12.0;
                let pose = Isometry3::from_parts(
                    Translation3::new(x, y, table.height),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
                );
                if !base.iter().all(|c| {
                    let p = pose * c;
                    table.contains_xy(p.x, p.y, margin)
                }) {
                    continue;
                }
                let d = clutter
                    .iter()
                    .map(|o| object_distance(object, &pose, &o.object, &o.pose.iso()))
                    .fold(f64::INFINITY, f64::min);
                poses.push((d, [x, y, yaw]));
            }
        }
    }
    println!(
        "{} on the place table with {} clutter objects, {} poses inside the margin",
        object.name,
        clutter.len(),
        poses.len()
    );
    for clearance in [0.005, 0.01, 0.02, 0.03] {
        let free: Vec<&[f64; 3]> = poses.iter().filter(|(d, _)| *d >= clearance).map(|(_, p)| p).collect();
        let to_corner = |p: &[f64; 3]| (p[0] - CORNER[0]).hypot(p[1] - CORNER[1]);
        match free.iter().min_by(|a, b| to_corner(a).total_cmp(&to_corner(b))) {
            Some(p) => println!(
                "  clearance {clearance:.3} m: {:5} free; nearest the corner {:.3} m away, at ({:.2}, {:.2}), yaw {:.0}°",
                free.len(),
                to_corner(p),
                p[0],
                p[1],
                p[2].to_degrees()
            ),
            None => println!("  clearance {clearance:.3} m:     0 free"),
        }
    }
    Ok(())
}
