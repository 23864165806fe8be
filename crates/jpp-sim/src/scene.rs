//! Scenes: tables, the robot base, and objects in stable poses; a seeded
//! generator of pick-and-place scenes; JSON files.
//!
//! World frame: z up, metres; the robot base frame is `robot_base` in it
//! (the generator puts it at the origin). A table is a box whose top face
//! is at `height`.

use std::f64::consts::PI;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rapier3d::parry::query;
use serde::{Deserialize, Serialize};

use crate::object::{ObjectSpec, Split, in_split, standard_library};
use crate::pose::{Pose, to_rapier};
use crate::{Error, Result};

/// Thickness of every table box (metres).
pub const TABLE_THICKNESS: f64 = 0.04;

/// A rectangular table, axis-aligned in the world.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Table {
    /// Name (`"pick"`, `"place"`, …).
    pub name: String,
    /// Centre of the top face in x, y (metres).
    pub centre: [f64; 2],
    /// Side lengths in x, y (metres): the footprint.
    pub size: [f64; 2],
    /// Height of the top face (metres).
    pub height: f64,
    /// Friction coefficient of the top.
    #[serde(default = "default_table_friction")]
    pub friction: f64,
}

fn default_table_friction() -> f64 {
    0.8
}

impl Table {
    /// True if (x, y) lies on the footprint, `margin` inside its edges.
    pub fn contains_xy(&self, x: f64, y: f64, margin: f64) -> bool {
        (x - self.centre[0]).abs() <= self.size[0] / 2.0 - margin
            && (y - self.centre[1]).abs() <= self.size[1] / 2.0 - margin
    }

    /// Pose of the table box's centre.
    pub fn box_pose(&self) -> Isometry3<f64> {
        Isometry3::translation(self.centre[0], self.centre[1], self.height - TABLE_THICKNESS / 2.0)
    }

    /// Half extents of the table box.
    pub fn half_extents(&self) -> [f64; 3] {
        [self.size[0] / 2.0, self.size[1] / 2.0, TABLE_THICKNESS / 2.0]
    }
}

/// An object placed in a scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneObject {
    /// Unique id within the scene.
    pub id: String,
    /// The table it stands on.
    pub table: String,
    /// The object.
    pub object: ObjectSpec,
    /// Pose of the object frame in the world.
    pub pose: Pose,
}

/// A scene: robot base, tables, objects, and the object to move.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// Pose of the robot's base link in the world.
    pub robot_base: Pose,
    /// Tables.
    pub tables: Vec<Table>,
    /// Objects.
    pub objects: Vec<SceneObject>,
    /// Id of the object to pick, if any.
    #[serde(default)]
    pub target: Option<String>,
}

impl Scene {
    /// Reads and validates a scene file's JSON.
    pub fn from_json(text: &str) -> Result<Self> {
        let s: Scene = serde_json::from_str(text).map_err(|e| Error::Json(format!("scene: {e}")))?;
        s.validate()?;
        Ok(s)
    }

    /// Pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Checks ids, references and numbers.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::Invalid(m));
        self.robot_base.validate("robot_base").map_err(Error::Invalid)?;
        // Ids name the rendered cloud files (`<id>.ply`), table names the
        // folders of their views.
        let safe = |id: &str| !id.is_empty() && id.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
        for (i, t) in self.tables.iter().enumerate() {
            if t.size.iter().chain(&t.centre).chain([&t.height, &t.friction]).any(|v| !v.is_finite())
                || t.size.iter().any(|&s| s <= 0.0)
            {
                return bad(format!("table {:?}: sizes must be positive and finite", t.name));
            }
            if t.friction < 0.0 {
                return bad(format!("table {:?}: friction must be ≥ 0, got {}", t.name, t.friction));
            }
            if !safe(&t.name) {
                return bad(format!("table name {:?} must be letters, digits, '_' or '-'", t.name));
            }
            if self.tables[..i].iter().any(|u| u.name == t.name) {
                return bad(format!("table name {:?} appears twice", t.name));
            }
        }
        for (i, o) in self.objects.iter().enumerate() {
            if !safe(&o.id) || o.id == "environment" {
                return bad(format!(
                    "object id {:?} must be letters, digits, '_' or '-' (and not 'environment')",
                    o.id
                ));
            }
            o.object.validate().map_err(Error::Invalid)?;
            o.pose.validate(&o.id).map_err(Error::Invalid)?;
            if self.objects[..i].iter().any(|p| p.id == o.id) {
                return bad(format!("object id {:?} appears twice", o.id));
            }
            if !self.tables.iter().any(|t| t.name == o.table) {
                return bad(format!("object {:?} stands on unknown table {:?}", o.id, o.table));
            }
        }
        if let Some(t) = &self.target
            && self.object_index(t).is_none()
        {
            return bad(format!("target {t:?} is not an object of the scene"));
        }
        Ok(())
    }

    /// Index of the object with this id.
    pub fn object_index(&self, id: &str) -> Option<usize> {
        self.objects.iter().position(|o| o.id == id)
    }

    /// The table with this name.
    pub fn table(&self, name: &str) -> Option<&Table> {
        self.tables.iter().find(|t| t.name == name)
    }

    /// Smallest distance between object `i` and any other object (∞ if
    /// alone); negative values are not reported (0 means touching or
    /// overlapping).
    pub fn clearance(&self, i: usize) -> f64 {
        let o = &self.objects[i];
        self.objects
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != i)
            .map(|(_, p)| object_distance(&o.object, &o.pose.iso(), &p.object, &p.pose.iso()))
            .fold(f64::INFINITY, f64::min)
    }
}

/// Distance between two posed objects (0 when they touch or overlap),
/// part by part with parry.
pub fn object_distance(a: &ObjectSpec, xa: &Isometry3<f64>, b: &ObjectSpec, xb: &Isometry3<f64>) -> f64 {
    let mut best = f64::INFINITY;
    for (sa, pa) in a.shapes() {
        for (sb, pb) in b.shapes() {
            let d = query::distance(&to_rapier(&(xa * pa)), sa.as_ref(), &to_rapier(&(xb * pb)), sb.as_ref())
                .map(|d| d.distance as f64)
                .unwrap_or(0.0);
            best = best.min(d);
        }
    }
    best
}

/// What [`generate`] makes.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SceneConfig {
    /// Seed: the same seed gives the same scene.
    pub seed: u64,
    /// Clutter objects on the place table.
    pub place_clutter: usize,
    /// Clutter objects on the pick table beside the target.
    pub pick_clutter: usize,
    /// Objects are drawn from this half of the library.
    pub split: Split,
    /// Smallest gap between objects (metres).
    pub min_gap: f64,
    /// Smallest distance of an object's footprint from a table edge (metres).
    pub edge_margin: f64,
}

impl Default for SceneConfig {
    fn default() -> Self {
        Self { seed: 0, place_clutter: 5, pick_clutter: 0, split: Split::Train, min_gap: 0.03, edge_margin: 0.02 }
    }
}

/// The two tables of generated scenes: a pick table to the robot's right
/// and a place table to its left, both with their top at z = 0 (the robot
/// base's height) and within the iiwa's reach.
pub fn default_tables() -> Vec<Table> {
    vec![
        Table { name: "pick".into(), centre: [0.5, -0.4], size: [0.4, 0.4], height: 0.0, friction: 0.8 },
        Table { name: "place".into(), centre: [0.5, 0.35], size: [0.5, 0.5], height: 0.0, friction: 0.8 },
    ]
}

/// A pick-and-place scene: the target (the object to move) on the pick
/// table with `pick_clutter` others, and `place_clutter` objects on the
/// place table, every one upright at a random yaw, at least `min_gap`
/// apart. Objects are drawn from the standard library's `split`; spheres
/// are not used as clutter (they roll). Errors if the tables cannot hold
/// that many objects.
pub fn generate(cfg: &SceneConfig) -> Result<Scene> {
    let library = in_split(&standard_library(), cfg.split);
    let clutter: Vec<&ObjectSpec> = library.iter().filter(|o| !o.is_rotation_invariant()).collect();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(cfg.seed);
    let mut scene = Scene { robot_base: Pose::default(), tables: default_tables(), objects: vec![], target: None };
    let target = library[rng.random_range(0..library.len())].clone();
    place_random(&mut scene, &mut rng, cfg, "target", "pick", target)?;
    scene.target = Some("target".into());
    for (n, table) in [(cfg.pick_clutter, "pick"), (cfg.place_clutter, "place")] {
        for k in 0..n {
            let o = clutter[rng.random_range(0..clutter.len())].clone();
            place_random(&mut scene, &mut rng, cfg, &format!("{table}_clutter_{k}"), table, o)?;
        }
    }
    Ok(scene)
}

/// Puts `object` upright at a random free spot of `table` (rejection
/// sampling, 500 tries).
pub fn place_random(
    scene: &mut Scene,
    rng: &mut Xoshiro256PlusPlus,
    cfg: &SceneConfig,
    id: &str,
    table: &str,
    object: ObjectSpec,
) -> Result<()> {
    let t = scene.table(table).ok_or_else(|| Error::Invalid(format!("no table {table:?}")))?.clone();
    let r = object.footprint_radius() + cfg.edge_margin;
    let (hx, hy) = (t.size[0] / 2.0 - r, t.size[1] / 2.0 - r);
    if hx <= 0.0 || hy <= 0.0 {
        return Err(Error::Invalid(format!("object {:?} does not fit on table {table:?}", object.name)));
    }
    for _ in 0..500 {
        let x = t.centre[0] + rng.random_range(-hx..=hx);
        let y = t.centre[1] + rng.random_range(-hy..=hy);
        let yaw = rng.random_range(-PI..PI);
        let pose = Isometry3::from_parts(
            Translation3::new(x, y, t.height),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        );
        let free =
            scene.objects.iter().all(|o| object_distance(&object, &pose, &o.object, &o.pose.iso()) >= cfg.min_gap);
        if free {
            scene.objects.push(SceneObject { id: id.into(), table: table.into(), object, pose: Pose::from_iso(&pose) });
            return Ok(());
        }
    }
    Err(Error::Invalid(format!("no free spot for {id:?} on table {table:?} after 500 tries: too much clutter")))
}
