//! What the planner is given (clouds and the table) and what it builds from
//! it once per request: the place and grasp SDFs, the object's collision
//! points from its filled occupancy, and its voxel grid.

use std::time::Instant;

use nalgebra::{Point3, Vector2, Vector3};

use super::round::{RoundFit, mirrored};
use crate::grasp::{ObjectFrame, VoxelGrid, voxelize};
use crate::sdf::{Fill, Gradient, Grid, Sdf};
use crate::{Error, Result};

/// The placement surface: a horizontal rectangle at height `z`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Table {
    /// Lower x, y corner of the footprint (world, metres).
    pub min: [f64; 2],
    /// Upper x, y corner.
    pub max: [f64; 2],
    /// Height of the top surface.
    pub z: f64,
}

impl Table {
    /// Checks the corners are ordered and everything is finite.
    pub fn validate(&self) -> Result<()> {
        let all = [self.min[0], self.min[1], self.max[0], self.max[1], self.z];
        if all.iter().any(|v| !v.is_finite()) || self.min[0] >= self.max[0] || self.min[1] >= self.max[1] {
            return Err(Error::InvalidInput(format!(
                "table must be finite with min < max, got min {:?} max {:?} z {}",
                self.min, self.max, self.z
            )));
        }
        Ok(())
    }

    /// Signed distance of `p` to the table as a solid (the rectangle at the
    /// top, unbounded below) and its gradient.
    pub fn distance(&self, p: &Point3<f64>) -> (f64, Vector3<f64>) {
        let lo = Vector3::new(self.min[0], self.min[1], f64::NEG_INFINITY);
        let hi = Vector3::new(self.max[0], self.max[1], self.z);
        let outside = Vector3::from_fn(|i, _| {
            if p[i] < lo[i] {
                p[i] - lo[i]
            } else if p[i] > hi[i] {
                p[i] - hi[i]
            } else {
                0.0
            }
        });
        let n = outside.norm();
        if n > 0.0 {
            return (n, outside / n);
        }
        // Inside: the nearest face (the bottom is at −∞).
        let faces = [
            (p.x - lo.x, -Vector3::x()),
            (hi.x - p.x, Vector3::x()),
            (p.y - lo.y, -Vector3::y()),
            (hi.y - p.y, Vector3::y()),
            (hi.z - p.z, Vector3::z()),
        ];
        let (d, g) = faces.iter().min_by(|a, b| a.0.total_cmp(&b.0)).copied().unwrap_or((0.0, Vector3::z()));
        (-d, g)
    }
}

/// A planning request's geometry, in the world frame (metres).
#[derive(Clone, Debug)]
pub struct Scene {
    /// The object to pick, segmented.
    pub object: Vec<Point3<f64>>,
    /// Everything on and around the placement table (the table itself may be included).
    pub place: Vec<Point3<f64>>,
    /// Clutter around the object at the pick (without the object), if any.
    pub grasp: Option<Vec<Point3<f64>>>,
    /// The placement table.
    pub table: Table,
    /// Camera origin of the place cloud, if known: the place SDF's voxels
    /// are then filled `occlusion_thickness` behind what the camera saw and
    /// down to the table under that (`tabletop`: the clutter's unseen backs
    /// are solid); else only down to the table (`support`: what the camera
    /// did not see of the clutter is free).
    pub camera: Option<Point3<f64>>,
    /// Camera origin of the grasp cloud, if known (the same fill for the
    /// grasp SDF). The pick and place views often come from different
    /// cameras; one camera that saw both is given twice.
    pub grasp_camera: Option<Point3<f64>>,
    /// Camera origin of the object cloud, if known: the mirrored back
    /// ([`SceneOptions::mirror_object`]) then loses the points this camera
    /// saw through (nearer than what it saw along their ray, in the object
    /// cloud or in the grasp cloud when that came from the same camera).
    pub object_camera: Option<Point3<f64>>,
    /// One instance label per point of `place`, as an instance
    /// segmentation of the place view gives them: points with the same
    /// label belong to one object (the table's points may carry any
    /// label). With labels, [`SceneOptions::fill_place_shadow`] fills only
    /// the shadow an object casts on itself (an L's base behind its riser),
    /// never the space between two objects.
    pub place_labels: Option<Vec<u32>>,
}

impl Scene {
    /// The object and the place cloud on `table`, and nothing else known:
    /// no clutter at the pick, no cameras, no labels. Set the fields that
    /// are known with struct update syntax:
    /// `Scene { grasp: Some(clutter), ..Scene::new(object, place, table) }`.
    pub fn new(object: Vec<Point3<f64>>, place: Vec<Point3<f64>>, table: Table) -> Scene {
        Scene {
            object,
            place,
            grasp: None,
            table,
            camera: None,
            grasp_camera: None,
            object_camera: None,
            place_labels: None,
        }
    }
}

/// Sizes used to build a [`SceneModel`].
#[derive(Clone, Copy, Debug)]
pub struct SceneOptions {
    /// Voxel size of the place and grasp SDFs (metres).
    pub voxel_size: f64,
    /// Truncation of the SDFs (metres): clearances beyond it read as this.
    pub truncation: f64,
    /// Points at most this far above a supporting plane belong to the plane (metres).
    pub plane_band: f64,
    /// Depth of the solid behind seen surfaces, with a camera (metres; the
    /// `tabletop` fill, [`Scene::camera`]). In jpp-sim's unreachable-target
    /// trials (six scene seeds × planner seeds 0–2) 2, 3 and 5 cm placed
    /// 472, 481 and 467 of 540 against 470 without the fill; 3 cm halved
    /// the releases that failed (34 → 17) and left more trials without a
    /// plan (6 → 16) (`docs/results_analysis.md`, change 18).
    pub occlusion_thickness: f64,
    /// Voxel size of the object's collision points (metres).
    pub object_voxel: f64,
    /// Most voxels of one scene SDF (about 30 bytes each): a cloud whose box
    /// needs more is an error naming its span, not gigabytes allocated (a
    /// stray point metres away, or a view of the whole room). The default
    /// is 20 times a 0.8 × 0.6 × 0.4 m scene at 5 mm.
    pub max_voxels: usize,
    /// Most object collision points (the voxel grows until they fit).
    pub max_object_points: usize,
    /// Complete the object's unseen back by mirroring its cloud through
    /// the vertical axis at the centre of its bounding box, for its
    /// collision points (a single view sees only the near side; the grasp
    /// network still reads the cloud as seen). With
    /// [`Scene::object_camera`], mirrored points in space the camera saw
    /// empty are dropped.
    pub mirror_object: bool,
    /// With `mirror_object`, complete a round object about the axis of its
    /// seen side instead ([`RoundFit`]: one vertical axis and a radius per
    /// band of `object_voxel` height fitted to the cloud below its top):
    /// the cloud mirrored through that axis, and each band's circle where
    /// the seen side and its mirror image leave more than an eighth of it
    /// open (what clutter hid). A cloud that is not round within
    /// `round_tolerance`, or whose seen side is wider than
    /// `round_max_span`, is mirrored through its box's centre.
    pub round_object: bool,
    /// RMS distance from the fitted circles (metres) within which a seen
    /// side counts as round (jpp-sim's depth noise is 1 mm).
    pub round_tolerance: f64,
    /// With `round_object`, the widest seen side (radians around the
    /// fitted axis) completed about that axis; a wider one is mirrored
    /// through its box's centre. A clear view of a can sees 150–170° of it,
    /// and its box's centre is then the axis to a millimetre; where clutter
    /// hid part of it the view saw 65–85°, and the box's centre was up to
    /// 8 mm off in jpp-sim. With every round seen side completed (2π) the
    /// chips can, always seen clearly there, was modelled 4 % larger and
    /// the joint planner placed it in 7 runs fewer and 1 more
    /// (`docs/results_analysis.md`, change 21).
    pub round_max_span: f64,
    /// How much nearer the camera than what it saw along the ray a
    /// mirrored point must lie to be dropped as seen-empty (metres).
    pub carve_tolerance: f64,
    /// With [`Scene::object_camera`], fill the object's self-shadow: a
    /// column of its footprint with no seen point, between two seen
    /// columns along the camera's horizontal ray, is solid up to the lower
    /// of the two (the base an L's riser hides). Behind a convex object
    /// nothing brackets the shadow, so nothing is added. Off: it halves
    /// the error of the L-shapes' models in jpp-sim and placed no more
    /// (`docs/results_analysis.md`, "Measured and not kept", 2026-12-21).
    pub fill_shadow: bool,
    /// The same for the place scene's clutter, with [`Scene::camera`]:
    /// what lies hidden between two seen clutter columns along the place
    /// camera's horizontal ray, and the camera did not see through, is
    /// solid up to the lower of the two (the base of an L behind its
    /// riser). With [`Scene::place_labels`] only the columns of one object
    /// bracket a run, so the space between two objects stays as it was;
    /// without, the clutter is taken as one, and only runs up to
    /// `place_shadow_max_gap` are filled. On: in jpp-sim's
    /// unreachable-target trials (six scene seeds × planner seeds 0–2)
    /// joint placed 483 of 540 with labels against 479 without the fill
    /// (failed releases 23 → 17), and 479 without labels
    /// (`docs/results_analysis.md`, change 20).
    pub fill_place_shadow: bool,
    /// With `fill_place_shadow`, the longest hidden run (metres, along the
    /// camera's horizontal ray between the two seen columns) that is
    /// filled: without labels, the base behind a riser rather than the
    /// shadow between two objects (∞ fills every run). Labelled objects'
    /// own runs were all shorter in jpp-sim (8 cm and ∞ planned alike).
    pub place_shadow_max_gap: f64,
    /// The gradient the solve's clearance rows read from the SDFs:
    /// [`Gradient::Blended`] (the voxels' gradients interpolated, the
    /// default; continuous across voxel faces) or [`Gradient::Slope`] (the
    /// derivative of the interpolated distance, exact for the row's value,
    /// jumping at voxel faces; its distance is the blend's to rounding, and
    /// the motion checks read that too). In jpp-sim's unreachable-target
    /// trials (six scene seeds × planner seeds 0–2) the joint planner placed
    /// 484 of 540 with the blend and 473 with the slope
    /// (`docs/results_analysis.md`, "Measured and not kept").
    pub sdf_gradient: Gradient,
}

impl Default for SceneOptions {
    fn default() -> Self {
        Self {
            voxel_size: 0.005,
            truncation: 0.1,
            plane_band: 0.01,
            occlusion_thickness: 0.03,
            object_voxel: 0.01,
            max_voxels: 32_000_000,
            max_object_points: 160,
            mirror_object: true,
            round_object: true,
            round_tolerance: 0.0015,
            round_max_span: 0.75 * std::f64::consts::PI,
            carve_tolerance: 0.015,
            fill_shadow: false,
            fill_place_shadow: true,
            place_shadow_max_gap: 0.08,
            sdf_gradient: Gradient::Blended,
        }
    }
}

/// The object to pick, as the planner uses it.
#[derive(Clone, Debug)]
pub struct ObjectModel {
    /// The cloud as seen (world).
    pub cloud: Vec<Point3<f64>>,
    /// Its object frame (centroid, z up, principal axis).
    pub frame: ObjectFrame,
    /// Height of the surface it stands on: its lowest seen point.
    pub support_z: f64,
    /// Collision points (world, as seen): the surface voxels of its
    /// occupancy filled down to `support_z`, so its unseen back counts.
    pub points: Vec<Point3<f64>>,
    /// The 32³ grid the grasp network reads.
    pub voxels: VoxelGrid,
    /// A sphere around `points` (centre, radius), to skip exact checks far away.
    pub bound: (Point3<f64>, f64),
    /// The round fit its unseen back was completed from
    /// ([`SceneOptions::round_object`]); `None`: mirrored through its box's
    /// centre, or not completed.
    pub round: Option<RoundFit>,
}

/// A scene made ready for planning.
#[derive(Clone, Debug)]
pub struct SceneModel {
    /// The table.
    pub table: Table,
    /// The object.
    pub object: ObjectModel,
    /// Place-scene points above the table plane (the clutter): the place
    /// cloud's first, then the hidden solid between them
    /// ([`SceneOptions::fill_place_shadow`]), then those of the objects
    /// placed since ([`add_placed`](Self::add_placed)).
    pub clutter: Vec<Point3<f64>>,
    /// How many of `clutter` came from the place cloud.
    pub seen_clutter: usize,
    /// How the place cloud's points fill the place SDF (`tabletop` with its
    /// camera, else `support`; placed objects' points, complete models,
    /// always `support`).
    pub place_fill: Fill,
    /// SDF of the clutter (None when there is none: everything is free).
    pub place_sdf: Option<Sdf>,
    /// Grasp-scene points above the object's support plane.
    pub grasp_clutter: Vec<Point3<f64>>,
    /// SDF of the grasp scene, if one was given and is not empty.
    pub grasp_sdf: Option<Sdf>,
    /// SDF of the object where it stands (its cloud, mirrored when
    /// `mirror_object`, filled down to its support plane): the hand must
    /// reach the grasp without pushing into it.
    pub object_sdf: Option<Sdf>,
    /// Seconds spent building the SDFs and the object model.
    pub build_seconds: f64,
    /// The options used.
    pub options: SceneOptions,
}

fn check_cloud(name: &str, points: &[Point3<f64>], allow_empty: bool) -> Result<()> {
    if points.is_empty() && !allow_empty {
        return Err(Error::InvalidInput(format!("{name} cloud is empty")));
    }
    if let Some(i) = points.iter().position(|p| !p.coords.iter().all(|c| c.is_finite())) {
        return Err(Error::InvalidInput(format!(
            "{name} cloud has a non-finite point at index {i} ({} points in all); drop invalid pixels before planning",
            points.len()
        )));
    }
    Ok(())
}

/// The points of a placed object above the table's plane band (those in
/// it are table, as in a seen cloud). A placement with points but none
/// above the band is refused: it would add nothing to the scene without a
/// word, and is most likely given in another frame or in other units (an
/// object thinner than `plane_band` would be missed in a seen cloud too).
/// An empty placement adds nothing and is no error.
fn placed_above_table(points: &[Point3<f64>], table_z: f64, plane_band: f64) -> Result<Vec<Point3<f64>>> {
    check_cloud("placed object", points, true)?;
    let above: Vec<Point3<f64>> = points.iter().filter(|p| p.z > table_z + plane_band).copied().collect();
    if above.is_empty() && !points.is_empty() {
        let top = points.iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max);
        return Err(Error::InvalidInput(format!(
            "placed object: none of its {} points is above the table's plane band (its highest is at z {top:.4} m, \
             the band ends at z {:.4} m = table z + plane_band), so it would add nothing to the scene; is the \
             placement in the scene's frame and in metres?",
            points.len(),
            table_z + plane_band
        )));
    }
    Ok(above)
}

/// The SDF of `points`, on a grid around them (None for no points).
fn scene_sdf(points: &[Point3<f64>], fill: Fill, opts: &SceneOptions) -> Result<Option<Sdf>> {
    scene_sdf_of(&[(points, fill)], opts)
}

/// The SDF of several point sets, each with its fill, on a grid around all
/// of them (None for no points).
fn scene_sdf_of(parts: &[(&[Point3<f64>], Fill)], opts: &SceneOptions) -> Result<Option<Sdf>> {
    let Some(grid) = scene_grid(parts, opts)? else { return Ok(None) };
    let Some(((first, fill), rest)) = parts.split_first() else { return Ok(None) };
    let mut sdf = Sdf::from_points(grid, opts.truncation, first, fill)?.0;
    for (points, fill) in rest {
        sdf.add_points(points, fill)?;
    }
    Ok(Some(sdf))
}

/// The grid of [`scene_sdf_of`] for `parts` (None for no points), or why
/// there is none: one over [`SceneOptions::max_voxels`].
fn scene_grid(parts: &[(&[Point3<f64>], Fill)], opts: &SceneOptions) -> Result<Option<Grid>> {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for (points, fill) in parts {
        for p in *points {
            lo = lo.inf(&p.coords);
            hi = hi.sup(&p.coords);
        }
        if let (false, Fill::Support { table_z } | Fill::Tabletop { table_z, .. }) = (points.is_empty(), fill) {
            lo.z = lo.z.min(*table_z);
        }
    }
    if lo.x > hi.x {
        return Ok(None);
    }
    // Room for the fill behind the points too, so that no ray is cut at
    // the grid's edge (a rebuild on a larger grid would not cut it); the
    // truncation's half covers the default 3 cm.
    let behind = parts
        .iter()
        .map(|(_, f)| match f {
            Fill::Occlusion { thickness, .. } | Fill::Tabletop { thickness, .. } => *thickness,
            _ => 0.0,
        })
        .fold(0.0, f64::max);
    let pad = Vector3::repeat((opts.truncation * 0.5).max(behind) + 2.0 * opts.voxel_size);
    let span = hi - lo + 2.0 * pad;
    let voxels = span.iter().map(|s| (s / opts.voxel_size).ceil()).product::<f64>();
    if voxels > opts.max_voxels as f64 {
        return Err(Error::InvalidInput(format!(
            "the clouds span {:.2} × {:.2} × {:.2} m (from {:?} to {:?}): {voxels:.3e} voxels of {} m, over \
             SceneOptions::max_voxels ({}); crop the cloud to the table, or drop stray points",
            span.x,
            span.y,
            span.z,
            lo.as_slice(),
            hi.as_slice(),
            opts.voxel_size,
            opts.max_voxels
        )));
    }
    Ok(Some(Grid::from_bounds(Point3::from(lo - pad), Point3::from(hi + pad), opts.voxel_size)?))
}

/// Refuses `placed` (objects placed in `scene` since its place cloud was
/// seen) if the place SDF of the scene with them would span more than
/// [`SceneOptions::max_voxels`], with the build's message: a placement
/// given in the wrong units or frame, say. For a stored scene without a
/// model yet, where nothing else checks a placement before the first plan.
/// The grid is judged as a rebuild around the seen clutter and the placed
/// points would make it: the grid of [`SceneModel::build_with_placed`]
/// covers as much, and more by the hidden parts it fills, unless the placed
/// points all fall in the pad of the grid it first builds (it then keeps
/// that grid): only within a pad's width of the limit is this the stricter.
/// A placed object with no point above the table's plane band is refused,
/// as [`SceneModel::add_placed`] refuses it.
pub fn check_place_span(scene: &Scene, placed: &[&[Point3<f64>]], opts: &SceneOptions) -> Result<()> {
    let seen: Vec<Point3<f64>> =
        scene.place.iter().filter(|p| p.z > scene.table.z + opts.plane_band).copied().collect();
    let placed: Vec<Point3<f64>> = placed
        .iter()
        .map(|p| placed_above_table(p, scene.table.z, opts.plane_band))
        .collect::<Result<Vec<_>>>()?
        .concat();
    let fills = [
        (seen.as_slice(), fill_for(scene.camera, scene.table.z, opts)),
        (&placed, Fill::Support { table_z: scene.table.z }),
    ];
    scene_grid(&fills, opts).map(|_| ())
}

/// The nearest depth a camera saw in each direction: a depth image of the
/// clouds it took, rebuilt on a grid of [`SeenDepth::BIN`]-wide cells of
/// the image plane (normal to the camera's ray to `towards`).
struct SeenDepth {
    camera: Point3<f64>,
    /// Optical axis and the image plane's two axes.
    axes: [Vector3<f64>; 3],
    nearest: std::collections::HashMap<(i64, i64), f64>,
}

impl SeenDepth {
    /// Cell width on the image plane at unit depth: about two pixels of
    /// jpp-sim's camera (60° over 240 rows), so that a surface seen leaves
    /// few cells empty (an empty cell drops nothing).
    const BIN: f64 = 0.008;

    fn new<'a>(
        camera: Point3<f64>,
        towards: &Point3<f64>,
        clouds: impl IntoIterator<Item = &'a [Point3<f64>]>,
    ) -> Self {
        let axis = (towards - camera).try_normalize(1e-9).unwrap_or(-Vector3::z());
        let side = axis.cross(&Vector3::z()).try_normalize(1e-6).unwrap_or(Vector3::x());
        let mut seen = Self { camera, axes: [axis, side, axis.cross(&side)], nearest: Default::default() };
        for p in clouds.into_iter().flatten() {
            if let Some((cell, depth)) = seen.cell(p) {
                let d = seen.nearest.entry(cell).or_insert(f64::INFINITY);
                *d = d.min(depth);
            }
        }
        seen
    }

    /// The image cell `p` projects into and its distance from the camera
    /// (None behind the camera).
    fn cell(&self, p: &Point3<f64>) -> Option<((i64, i64), f64)> {
        let v = p - self.camera;
        let s = v.dot(&self.axes[0]);
        (s > 1e-6).then(|| {
            let at = |a: &Vector3<f64>| (v.dot(a) / s / Self::BIN).floor() as i64;
            ((at(&self.axes[1]), at(&self.axes[2])), v.norm())
        })
    }

    /// Whether the camera saw something more than `tolerance` beyond `p`
    /// along its ray: `p` is then in space seen empty.
    fn saw_through(&self, p: &Point3<f64>, tolerance: f64) -> bool {
        self.cell(p).and_then(|(c, depth)| self.nearest.get(&c).map(|&seen| seen > depth + tolerance)).unwrap_or(false)
    }
}

/// The object's self-shadow, as points on the top of its hidden columns
/// (the object's solid fills below them to the support): on a grid of `h`
/// cells over the seen cloud's xy box, a cell with no seen point that has
/// seen cells on both sides along the camera's horizontal ray through it,
/// nearer and farther, at most `max_gap` apart, at the lower of their two
/// heights. Each such cell gets points at most `spacing` apart. Errors
/// where the cloud's box holds more than [`MAX_SHADOW_CELLS`] cells (a
/// stray point metres from the rest, as a depth camera's outliers are).
fn shadow_gaps(
    cloud: &[Point3<f64>],
    camera: &Point3<f64>,
    h: f64,
    spacing: f64,
    max_gap: f64,
) -> Result<Vec<Point3<f64>>> {
    if cloud.is_empty() {
        return Ok(vec![]);
    }
    let k = (h / spacing).ceil().max(1.0) as usize;
    let cell = |x: f64, y: f64| ((x / h).floor() as i64, (y / h).floor() as i64);
    let mut top: std::collections::HashMap<(i64, i64), f64> = Default::default();
    let (mut lo, mut hi) = ((i64::MAX, i64::MAX), (i64::MIN, i64::MIN));
    for p in cloud {
        let c = cell(p.x, p.y);
        let z = top.entry(c).or_insert(f64::NEG_INFINITY);
        *z = z.max(p.z);
        lo = (lo.0.min(c.0), lo.1.min(c.1));
        hi = (hi.0.max(c.0), hi.1.max(c.1));
    }
    let inside = |c: (i64, i64)| c.0 >= lo.0 && c.0 <= hi.0 && c.1 >= lo.1 && c.1 <= hi.1;
    // (In f64: the cell indices of far points saturate, and their span would overflow.)
    let (nx, ny) = (hi.0 as f64 - lo.0 as f64 + 1.0, hi.1 as f64 - lo.1 as f64 + 1.0);
    if nx * ny > MAX_SHADOW_CELLS as f64 {
        return Err(Error::InvalidInput(format!(
            "the shadow fill's grid over the cloud would be {nx} × {ny} cells of {h} m (at most {MAX_SHADOW_CELLS}): \
             the cloud spans {:.1} × {:.1} m; crop it to the table, or drop stray points",
            nx * h,
            ny * h
        )));
    }
    // A seen cell farther than `max_gap` from a hidden one cannot bracket it.
    let steps = (2.0 * (nx.hypot(ny) + 2.0)).min((2.0 * max_gap / h).ceil()) as usize;
    let mut out = vec![];
    for i in lo.0..=hi.0 {
        for j in lo.1..=hi.1 {
            if top.contains_key(&(i, j)) {
                continue;
            }
            let centre = Vector2::new((i as f64 + 0.5) * h, (j as f64 + 0.5) * h);
            let Some(away) = (centre - camera.xy().coords).try_normalize(1e-6) else { continue };
            // The first seen cell along ±`away`, in half-cell steps.
            let first = |sign: f64| {
                (1..=steps)
                    .map(|k| centre + away * (sign * 0.5 * h * k as f64))
                    .map(|q| cell(q.x, q.y))
                    .take_while(|&c| inside(c))
                    .enumerate()
                    .find_map(|(k, c)| top.get(&c).map(|&z| (k + 1, z)))
            };
            if let (Some((kn, near)), Some((kf, far))) = (first(-1.0), first(1.0))
                && (kn + kf) as f64 * 0.5 * h <= max_gap
            {
                let at = |n: usize, base: f64| base + (n as f64 + 0.5) * h / k as f64;
                for (a, b) in (0..k).flat_map(|a| (0..k).map(move |b| (a, b))) {
                    out.push(Point3::new(at(a, i as f64 * h), at(b, j as f64 * h), near.min(far)));
                }
            }
        }
    }
    Ok(out)
}

/// The most cells the shadow fill's grid may have: a 20 m square at the
/// default 1 cm (`SceneOptions::object_voxel`).
pub const MAX_SHADOW_CELLS: usize = 4_000_000;

fn fill_for(camera: Option<Point3<f64>>, support_z: f64, opts: &SceneOptions) -> Fill {
    match camera {
        Some(camera) => Fill::Tabletop { camera, thickness: opts.occlusion_thickness, table_z: support_z },
        None => Fill::Support { table_z: support_z },
    }
}

/// Surface voxels (those with an empty 6-neighbour) of the object's
/// occupancy, filled down to its support plane, at voxel size `h`.
fn object_points(cloud: &[Point3<f64>], support_z: f64, h: f64) -> Result<Vec<Point3<f64>>> {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for p in cloud {
        lo = lo.inf(&p.coords);
        hi = hi.sup(&p.coords);
    }
    lo.z = lo.z.min(support_z);
    let grid = Grid::from_bounds(Point3::from(lo.add_scalar(-h)), Point3::from(hi.add_scalar(h)), h)?;
    let (sdf, _) = Sdf::from_points(grid, 2.0 * h, cloud, &Fill::Support { table_z: support_z })?;
    let grid = sdf.grid().clone();
    let d = grid.dims();
    let occupied = |i: isize, j: isize, k: isize| {
        i >= 0
            && j >= 0
            && k >= 0
            && (i as usize) < d[0]
            && (j as usize) < d[1]
            && (k as usize) < d[2]
            && sdf.is_occupied([i as usize, j as usize, k as usize])
    };
    let mut out = Vec::new();
    for i in 0..d[0] {
        for j in 0..d[1] {
            for k in 0..d[2] {
                let (a, b, c) = (i as isize, j as isize, k as isize);
                if !occupied(a, b, c) {
                    continue;
                }
                let shell = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]
                    .iter()
                    .any(|(x, y, z)| !occupied(a + x, b + y, c + z));
                if shell {
                    out.push(grid.voxel_center([i, j, k]));
                }
            }
        }
    }
    Ok(out)
}

impl SceneModel {
    /// Checks the clouds and builds the SDFs and the object model.
    pub fn build(scene: &Scene, opts: &SceneOptions) -> Result<Self> {
        let start = Instant::now();
        scene.table.validate()?;
        check_cloud("object", &scene.object, false)?;
        check_cloud("place", &scene.place, true)?;
        if let Some(g) = &scene.grasp {
            check_cloud("grasp", g, true)?;
        }
        for (name, c) in
            [("camera", scene.camera), ("grasp camera", scene.grasp_camera), ("object camera", scene.object_camera)]
        {
            if let Some(c) = c
                && !c.coords.iter().all(|v| v.is_finite())
            {
                return Err(Error::InvalidInput(format!("{name} origin is not finite")));
            }
        }
        for (name, v) in [
            ("voxel_size", opts.voxel_size),
            ("truncation", opts.truncation),
            ("object_voxel", opts.object_voxel),
            ("plane_band", opts.plane_band),
            ("carve_tolerance", opts.carve_tolerance),
            ("round_tolerance", opts.round_tolerance),
            ("round_max_span", opts.round_max_span),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::InvalidInput(format!("scene option {name} must be > 0, got {v}")));
            }
        }
        if opts.place_shadow_max_gap.is_nan() || opts.place_shadow_max_gap <= 0.0 {
            return Err(Error::InvalidInput(format!(
                "scene option place_shadow_max_gap must be > 0 (∞ for every run), got {}",
                opts.place_shadow_max_gap
            )));
        }
        if let Some(labels) = &scene.place_labels
            && labels.len() != scene.place.len()
        {
            return Err(Error::InvalidInput(format!(
                "the place cloud has {} points but {} instance labels (one per point)",
                scene.place.len(),
                labels.len()
            )));
        }
        let frame = ObjectFrame::from_cloud(&scene.object)?;
        let voxels = voxelize(&scene.object)?;
        let support_z = scene.object.iter().map(|p| p.z).fold(f64::INFINITY, f64::min);
        let mut solid = scene.object.clone();
        // What the object's camera saw, to drop guessed solid in space it saw empty.
        let seen = scene.object_camera.filter(|_| opts.mirror_object || opts.fill_shadow).map(|camera| {
            let same_view = scene.grasp_camera.is_none_or(|g| (g - camera).norm() < 1e-6);
            let background = if same_view { scene.grasp.as_deref().unwrap_or(&[]) } else { &[] };
            let centre = Point3::from(frame.pose.translation.vector);
            SeenDepth::new(camera, &centre, [scene.object.as_slice(), background])
        });
        let unseen = |p: &Point3<f64>| seen.as_ref().is_none_or(|s| !s.saw_through(p, opts.carve_tolerance));
        let round = (opts.mirror_object && opts.round_object)
            .then(|| RoundFit::fit(&scene.object, opts.object_voxel, opts.round_tolerance))
            .flatten()
            .filter(|fit| fit.span <= opts.round_max_span);
        if let Some(fit) = &round {
            solid.extend(fit.completion(&scene.object, 0.5 * opts.object_voxel).into_iter().filter(unseen));
        } else if opts.mirror_object {
            let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
            for p in &scene.object {
                lo = [lo[0].min(p.x), lo[1].min(p.y)];
                hi = [hi[0].max(p.x), hi[1].max(p.y)];
            }
            let c = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
            solid.extend(mirrored(&scene.object, c).filter(unseen));
        }
        if opts.fill_shadow
            && let Some(camera) = scene.object_camera
        {
            solid.extend(
                shadow_gaps(&scene.object, &camera, opts.object_voxel, 0.5 * opts.voxel_size, f64::INFINITY)?
                    .into_iter()
                    .filter(unseen),
            );
        }
        let mut h = opts.object_voxel;
        let points = loop {
            let pts = object_points(&solid, support_z, h)?;
            if pts.len() <= opts.max_object_points.max(8) {
                break pts;
            }
            h *= 1.25;
        };
        let centre = points.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / points.len().max(1) as f64;
        let radius = points.iter().map(|p| (p.coords - centre).norm()).fold(0.0, f64::max);
        let bound = (Point3::from(centre), radius);
        let object = ObjectModel { cloud: scene.object.clone(), frame, support_z, points, voxels, bound, round };
        let object_sdf = scene_sdf(&solid, Fill::Support { table_z: support_z }, opts)?;

        let table = scene.table;
        let above_table = |p: &Point3<f64>| p.z > table.z + opts.plane_band;
        let mut clutter: Vec<Point3<f64>> = scene.place.iter().filter(|p| above_table(p)).copied().collect();
        let seen_clutter = clutter.len();
        if opts.fill_place_shadow
            && let Some(camera) = scene.camera
            && !clutter.is_empty()
        {
            let centre = clutter.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / clutter.len() as f64;
            let seen = SeenDepth::new(camera, &Point3::from(centre), [scene.place.as_slice()]);
            let gaps = |o: &[Point3<f64>]| {
                shadow_gaps(o, &camera, opts.object_voxel, 0.5 * opts.voxel_size, opts.place_shadow_max_gap)
            };
            // Each labelled object's shadow on itself, or, without labels,
            // the clutter's as one.
            let hidden: Vec<Point3<f64>> = match &scene.place_labels {
                Some(labels) => {
                    let mut by: std::collections::BTreeMap<u32, Vec<Point3<f64>>> = Default::default();
                    for (p, l) in scene.place.iter().zip(labels).filter(|(p, _)| above_table(p)) {
                        by.entry(*l).or_default().push(*p);
                    }
                    by.values().map(|o| gaps(o)).collect::<Result<Vec<_>>>()?.concat()
                }
                None => gaps(&clutter)?,
            };
            let hidden = hidden.into_iter().filter(|p| !seen.saw_through(p, opts.carve_tolerance));
            clutter.extend(hidden);
        }
        let place_fill = fill_for(scene.camera, table.z, opts);
        let (seen, hidden) = clutter.split_at(seen_clutter);
        let place_sdf = scene_sdf_of(&[(seen, place_fill), (hidden, Fill::Support { table_z: table.z })], opts)?;
        let grasp_clutter: Vec<Point3<f64>> =
            scene.grasp.iter().flatten().filter(|p| p.z > support_z + opts.plane_band).copied().collect();
        let grasp_sdf = scene_sdf(&grasp_clutter, fill_for(scene.grasp_camera, support_z, opts), opts)?;
        Ok(Self {
            table,
            object,
            seen_clutter,
            clutter,
            place_fill,
            place_sdf,
            grasp_clutter,
            grasp_sdf,
            object_sdf,
            build_seconds: start.elapsed().as_secs_f64(),
            options: *opts,
        })
    }

    /// [`build`](Self::build), then each of `placed` (objects placed in the
    /// scene since its place cloud was seen, in order) added with
    /// [`add_placed`](Self::add_placed): the model that a model built
    /// before those placements and updated by them is. A stored scene's
    /// model is built so whether or not one was built before the
    /// placements, so that the order of plans and placements does not
    /// change it (a placed object folded into `scene.place` would be taken
    /// for clutter the camera saw, and given the camera's fill).
    pub fn build_with_placed(scene: &Scene, placed: &[Vec<Point3<f64>>], opts: &SceneOptions) -> Result<Self> {
        let mut model = Self::build(scene, opts)?;
        for points in placed {
            model.add_placed(points)?;
        }
        Ok(model)
    }

    /// Replaces the pick side (the object and the grasp scene) from
    /// `scene`, keeping the place scene and its SDF as they are: for a
    /// sequence of picks into one place scene, updated by
    /// [`add_placed`](Self::add_placed) rather than rebuilt.
    pub fn replace_pick(&mut self, scene: &Scene) -> Result<()> {
        let start = Instant::now();
        let mut fresh = Self::build(
            &Scene {
                object: scene.object.clone(),
                place: vec![],
                place_labels: None,
                grasp: scene.grasp.clone(),
                ..scene.clone()
            },
            &self.options,
        )?;
        self.object = fresh.object;
        self.grasp_clutter = std::mem::take(&mut fresh.grasp_clutter);
        self.grasp_sdf = fresh.grasp_sdf.take();
        self.object_sdf = fresh.object_sdf.take();
        self.build_seconds = start.elapsed().as_secs_f64();
        Ok(())
    }

    /// Adds a placed object's points to the place scene (incrementally).
    /// Points within [`SceneOptions::plane_band`] of the table top are
    /// table, as in a seen cloud. On an error (a non-finite point, points
    /// all in or below that band, a grid that cannot hold them) the model
    /// is as it was.
    pub fn add_placed(&mut self, points: &[Point3<f64>]) -> Result<()> {
        let table = self.table;
        let above = placed_above_table(points, table.z, self.options.plane_band)?;
        match &mut self.place_sdf {
            Some(sdf) if above.iter().all(|p| sdf.grid().voxel_of(p).is_some()) => {
                // (All or nothing: jpp-sdf rolls a failed update back.)
                sdf.add_points(&above, &Fill::Support { table_z: table.z })?;
                self.clutter.extend(&above);
            }
            // Outside the grid: a grid around everything, each part with its fill.
            _ => {
                let mut clutter = self.clutter.clone();
                clutter.extend(&above);
                let (seen, placed) = clutter.split_at(self.seen_clutter.min(clutter.len()));
                let support = Fill::Support { table_z: table.z };
                self.place_sdf = scene_sdf_of(&[(seen, self.place_fill), (placed, support)], &self.options)?;
                self.clutter = clutter;
            }
        }
        Ok(())
    }
}

/// Distance of `p` to a scene SDF (the truncation when there is none) and
/// its gradient, of the kind the options ask for.
pub(crate) fn scene_distance(sdf: Option<&Sdf>, p: &Point3<f64>, options: &SceneOptions) -> (f64, Vector3<f64>) {
    match sdf {
        Some(s) => {
            let x = s.field().sample_with(p, options.sdf_gradient);
            (x.distance, x.gradient)
        }
        None => (options.truncation, Vector3::zeros()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn can(cx: f64, cy: f64, r: f64, h: f64) -> Vec<Point3<f64>> {
        // The camera-facing half of a cylinder's side and its top.
        let mut v = Vec::new();
        for i in 0..24 {
            let a = std::f64::consts::PI * (i as f64 / 23.0) - std::f64::consts::FRAC_PI_2 + std::f64::consts::PI;
            for k in 0..20 {
                v.push(Point3::new(cx + r * a.cos(), cy + r * a.sin(), h * k as f64 / 19.0));
            }
        }
        for i in 0..24 {
            for j in 0..24 {
                let (x, y) = (-r + 2.0 * r * i as f64 / 23.0, -r + 2.0 * r * j as f64 / 23.0);
                if x * x + y * y < r * r {
                    v.push(Point3::new(cx + x, cy + y, h));
                }
            }
        }
        v
    }

    #[test]
    fn table_distance_is_a_box_distance() {
        let t = Table { min: [0.0, 0.0], max: [1.0, 1.0], z: 0.0 };
        assert!((t.distance(&Point3::new(0.5, 0.5, 0.2)).0 - 0.2).abs() < 1e-12);
        assert!((t.distance(&Point3::new(-0.3, 0.5, -1.0)).0 - 0.3).abs() < 1e-12);
        assert!((t.distance(&Point3::new(1.3, 1.4, 0.0)).0 - 0.5).abs() < 1e-12);
        let (d, g) = t.distance(&Point3::new(0.5, 0.9, -0.05));
        assert!((d + 0.05).abs() < 1e-12 && (g - Vector3::z()).norm() < 1e-12);
    }

    #[test]
    fn object_points_cover_the_unseen_back_and_sdfs_exclude_the_table() {
        let object = can(0.5, -0.4, 0.033, 0.1);
        let mut place = can(0.5, 0.35, 0.04, 0.12);
        for i in 0..40 {
            for j in 0..40 {
                place.push(Point3::new(0.25 + i as f64 * 0.0125, 0.1 + j as f64 * 0.0125, 0.001));
            }
        }
        let scene = Scene::new(object, place, Table { min: [0.25, 0.1], max: [0.75, 0.6], z: 0.0 });
        let m = SceneModel::build(&scene, &SceneOptions::default()).unwrap();
        // The back half (x > centre) was never seen; the filled shell covers it.
        assert!(m.object.points.iter().any(|p| p.y > -0.4 + 0.02));
        assert!(m.object.points.len() <= 160);
        // The table points are not obstacles: above the table, far from the can, it is free.
        let sdf = m.place_sdf.as_ref().unwrap();
        let free = sdf.field().sample(&Point3::new(0.3, 0.15, 0.02)).distance;
        assert!(free > 0.05, "{free}");
        let inside = sdf.field().sample(&Point3::new(0.5, 0.35, 0.05)).distance;
        assert!(inside < 0.0, "{inside}");
    }

    /// The grasp SDF is filled from the grasp cloud's camera, not the place
    /// cloud's: a wall seen from −x at the pick fills behind it (+x) only
    /// when its own camera is given.
    #[test]
    fn the_grasp_sdf_is_filled_from_the_grasp_clouds_camera() {
        let mut wall = Vec::new();
        for i in 0..=20 {
            for j in 0..=20 {
                wall.push(Point3::new(0.6, -0.5 + 0.01 * i as f64, 0.02 + 0.005 * j as f64));
            }
        }
        let scene = |grasp_camera: Option<Point3<f64>>| Scene {
            grasp: Some(wall.clone()),
            // The place camera looks from the far side (+x) of the pick.
            camera: Some(Point3::new(1.2, -0.4, 0.07)),
            grasp_camera,
            ..Scene::new(
                can(0.45, -0.4, 0.03, 0.1),
                can(0.5, 0.35, 0.04, 0.12),
                Table { min: [0.25, 0.1], max: [0.75, 0.6], z: 0.0 },
            )
        };
        let at = |grasp_camera, x: f64| {
            let m = SceneModel::build(&scene(grasp_camera), &SceneOptions::default()).unwrap();
            m.grasp_sdf.as_ref().unwrap().field().sample(&Point3::new(x, -0.4, 0.07)).distance
        };
        // Seen from −x: 2 cm behind the wall is filled (distance 0 there),
        // 2 cm before it is 2 cm clear.
        let from_front = Some(Point3::new(0.0, -0.4, 0.07));
        assert!(at(from_front, 0.62) <= 0.0, "{}", at(from_front, 0.62));
        assert!(at(from_front, 0.58) > 0.015, "{}", at(from_front, 0.58));
        // No grasp camera: the support fill (the wall alone), whatever the
        // place camera saw; the place camera's fill would take 0.58 in.
        assert!(at(None, 0.58) > 0.015 && at(None, 0.62) > 0.015, "{} {}", at(None, 0.58), at(None, 0.62));
        let e = SceneModel::build(&scene(Some(Point3::new(f64::NAN, 0.0, 1.0))), &SceneOptions::default()).unwrap_err();
        assert!(e.to_string().contains("grasp camera origin is not finite"), "{e}");
    }

    /// With the place camera, the clutter's unseen back is solid (the
    /// `tabletop` fill), and stays so when a placed object outside the grid
    /// makes `add_placed` rebuild the SDF.
    #[test]
    fn the_place_camera_fills_the_clutters_unseen_back() {
        // The half of a can's side that faces −x, seen from −x and above.
        let shell: Vec<Point3<f64>> = can(0.5, 0.35, 0.04, 0.12).into_iter().filter(|p| p.z < 0.119).collect();
        let scene = |camera| Scene {
            camera,
            ..Scene::new(can(0.5, -0.4, 0.03, 0.1), shell.clone(), Table { min: [0.1, 0.1], max: [0.75, 0.6], z: 0.0 })
        };
        // Under 2 cm behind the seen side (x = 0.46 here), inside the real
        // can; the 3 cm fill along the camera's rays reaches it.
        let behind = Point3::new(0.478, 0.35, 0.03);
        let at = |m: &SceneModel, p: &Point3<f64>| m.place_sdf.as_ref().unwrap().field().sample(p).distance;
        let unseen = SceneModel::build(&scene(None), &SceneOptions::default()).unwrap();
        assert_eq!(unseen.place_fill.name(), "support");
        assert!(at(&unseen, &behind) > 0.01, "without a camera the back is free: {}", at(&unseen, &behind));
        let mut seen = SceneModel::build(&scene(Some(Point3::new(0.0, 0.35, 0.6))), &SceneOptions::default()).unwrap();
        assert_eq!(seen.place_fill.name(), "tabletop");
        assert!(at(&seen, &behind) <= 0.0, "{}", at(&seen, &behind));
        // A can placed far off the grid: rebuilt, the back still solid and
        // the placed can (a complete model, support fill) solid too.
        let placed = can(0.2, 0.2, 0.03, 0.1);
        assert!(placed.iter().any(|p| seen.place_sdf.as_ref().unwrap().grid().voxel_of(p).is_none()));
        // A placement with a non-finite point, or one a grid cannot hold:
        // errors, and the model is as it was.
        let before = (seen.clutter.len(), seen.place_sdf.as_ref().unwrap().grid().dims());
        for bad in [Point3::new(0.2, 0.2, f64::INFINITY), Point3::new(1e9, 0.2, 0.05)] {
            let mut with = placed.clone();
            with.push(bad);
            assert!(seen.add_placed(&with).is_err(), "{bad:?}");
            assert_eq!((seen.clutter.len(), seen.place_sdf.as_ref().unwrap().grid().dims()), before);
        }
        // The same, judged before any model (a stored scene's first plan
        // builds it with the placements): the one a grid cannot hold is
        // refused by the check and by the build alike, the others by neither.
        let sc = scene(Some(Point3::new(0.0, 0.35, 0.6)));
        let far = {
            let mut with = placed.clone();
            with.push(Point3::new(1e9, 0.2, 0.05));
            with
        };
        let opts = SceneOptions::default();
        assert!(check_place_span(&sc, &[&placed], &opts).is_ok());
        assert!(SceneModel::build_with_placed(&sc, std::slice::from_ref(&placed), &opts).is_ok());
        let e = check_place_span(&sc, &[&placed, &far], &opts).unwrap_err();
        assert!(e.to_string().contains("max_voxels"), "{e}");
        assert!(SceneModel::build_with_placed(&sc, &[placed.clone(), far], &opts).is_err());
        // A placement given in millimetres or a frame 1 m down: no point
        // above the table's band, refused by name in both paths (it added
        // nothing before), and the model as it was.
        let below: Vec<Point3<f64>> = placed.iter().map(|p| Point3::new(p.x, p.y, p.z - 1.0)).collect();
        let e = check_place_span(&sc, &[&placed, &below], &opts).unwrap_err();
        assert!(e.to_string().contains(&format!("none of its {} points is above the table", below.len())), "{e}");
        let e = seen.add_placed(&below).unwrap_err();
        assert!(e.to_string().contains("is the placement in the scene's frame"), "{e}");
        assert_eq!((seen.clutter.len(), seen.place_sdf.as_ref().unwrap().grid().dims()), before);
        // One point above the band is enough, and an empty placement is no error.
        let mut one_up = below.clone();
        one_up.push(Point3::new(0.2, 0.2, 0.05));
        assert!(check_place_span(&sc, &[&one_up, &[]], &opts).is_ok());
        seen.add_placed(&placed).unwrap();
        assert_eq!(seen.seen_clutter, unseen.clutter.len());
        assert!(at(&seen, &behind) <= 0.0, "after the rebuild: {}", at(&seen, &behind));
        assert!(at(&seen, &Point3::new(0.2, 0.2, 0.05)) <= 0.0);
    }

    #[test]
    fn bad_clouds_are_errors() {
        let t = Table { min: [0.0, 0.0], max: [1.0, 1.0], z: 0.0 };
        let empty = Scene::new(vec![], vec![], t);
        let e = SceneModel::build(&empty, &SceneOptions::default()).unwrap_err();
        assert!(e.to_string().contains("object cloud is empty"), "{e}");
        let mut nan = Scene { object: can(0.5, 0.5, 0.03, 0.1), ..empty.clone() };
        nan.place.push(Point3::new(f64::NAN, 0.0, 0.0));
        let e = SceneModel::build(&nan, &SceneOptions::default()).unwrap_err();
        assert!(e.to_string().contains("place cloud has a non-finite point at index 0"), "{e}");
        let carve = SceneOptions { carve_tolerance: f64::NAN, ..SceneOptions::default() };
        let can_scene = Scene { object: can(0.5, 0.5, 0.03, 0.1), ..empty.clone() };
        let e = SceneModel::build(&can_scene, &carve).unwrap_err();
        assert!(e.to_string().contains("scene option carve_tolerance must be > 0"), "{e}");
        for tolerance in [f64::NAN, 0.0, -0.001] {
            let opts = SceneOptions { round_tolerance: tolerance, ..SceneOptions::default() };
            let e = SceneModel::build(&can_scene, &opts).unwrap_err();
            assert!(e.to_string().contains("scene option round_tolerance must be > 0"), "{e}");
        }
        for gap in [f64::NAN, 0.0] {
            let opts = SceneOptions { place_shadow_max_gap: gap, ..SceneOptions::default() };
            let e = SceneModel::build(&can_scene, &opts).unwrap_err();
            assert!(e.to_string().contains("place_shadow_max_gap must be > 0"), "{e}");
        }
        let every = SceneOptions { place_shadow_max_gap: f64::INFINITY, ..SceneOptions::default() };
        assert!(SceneModel::build(&can_scene, &every).is_ok());
        // One stray point kilometres away, with a camera (the shadow fill
        // on): an error naming the cloud's span, not a fill over 10^10
        // cells (or an i64 overflow at 3e7 m).
        for far in [50_000.0, 3e7] {
            let mut stray = Scene { camera: Some(Point3::new(-0.5, 0.0, 0.8)), ..can_scene.clone() };
            stray.place = can(0.6, 0.3, 0.03, 0.1);
            stray.place.push(Point3::new(far, far, 0.05));
            let e = SceneModel::build(&stray, &SceneOptions::default()).unwrap_err();
            assert!(e.to_string().contains("stray points"), "{e}");
        }
        // Without a camera, one 10 m off: the SDF would take 1e9 voxels
        // (28 GB), over max_voxels.
        let mut stray = Scene { place: can(0.6, 0.3, 0.03, 0.1), ..can_scene.clone() };
        stray.place.push(Point3::new(10.0, 10.0, 1.0));
        let e = SceneModel::build(&stray, &SceneOptions::default()).unwrap_err();
        assert!(e.to_string().contains("max_voxels") && e.to_string().contains("stray points"), "{e}");
    }

    /// What a pinhole camera at `eye` sees of axis-aligned boxes (lo, hi)
    /// standing on the table z = 0: the first hit of every ray of a
    /// 0.25°-spaced fan towards the origin (slab test), split into the
    /// boxes' points and the table's.
    fn cast(eye: Point3<f64>, boxes: &[([f64; 3], [f64; 3])]) -> (Vec<Point3<f64>>, Vec<Point3<f64>>) {
        let (object, table) = cast_labelled(eye, boxes);
        (object.into_iter().map(|(p, _)| p).collect(), table)
    }

    /// [`cast`] with the index of the box each point is on.
    #[allow(clippy::type_complexity)]
    fn cast_labelled(
        eye: Point3<f64>,
        boxes: &[([f64; 3], [f64; 3])],
    ) -> (Vec<(Point3<f64>, usize)>, Vec<Point3<f64>>) {
        let axis = (Point3::origin() - eye).normalize();
        let side = axis.cross(&Vector3::z()).normalize();
        let up = side.cross(&axis);
        let (mut object, mut table) = (Vec::new(), Vec::new());
        for i in -60..=60 {
            for j in -60..=60 {
                let (a, b) = (f64::from(i) * 0.25f64.to_radians(), f64::from(j) * 0.25f64.to_radians());
                let d = (axis + side * a.tan() + up * b.tan()).normalize();
                let hit_box = boxes
                    .iter()
                    .enumerate()
                    .filter_map(|(b, (lo, hi))| {
                        let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
                        for k in 0..3 {
                            let (u, v) = ((lo[k] - eye[k]) / d[k], (hi[k] - eye[k]) / d[k]);
                            t0 = t0.max(u.min(v));
                            t1 = t1.min(u.max(v));
                        }
                        (t0 <= t1).then_some((t0, b))
                    })
                    .fold((f64::INFINITY, 0), |a, h| if h.0 < a.0 { h } else { a });
                let hit_table = if d.z < 0.0 { -eye.z / d.z } else { f64::INFINITY };
                if hit_box.0 < hit_table {
                    object.push((eye + d * hit_box.0, hit_box.1));
                } else if hit_table.is_finite() {
                    table.push(eye + d * hit_table);
                }
            }
        }
        (object, table)
    }

    /// The model of `boxes` as the camera at `eye` sees them (the object
    /// cloud, the table behind it as the grasp cloud), with
    /// `object_camera` as the object cloud's camera.
    fn cast_model(
        eye: Point3<f64>,
        boxes: &[([f64; 3], [f64; 3])],
        object_camera: Option<Point3<f64>>,
        opts: &SceneOptions,
    ) -> SceneModel {
        let (object, table) = cast(eye, boxes);
        let scene = Scene {
            grasp: Some(table),
            object_camera,
            ..Scene::new(object, vec![], Table { min: [0.5, -0.2], max: [0.9, 0.2], z: 0.0 })
        };
        SceneModel::build(&scene, opts).unwrap()
    }

    /// The object SDF at (x, 0, z).
    fn at(m: &SceneModel, x: f64, z: f64) -> f64 {
        m.object_sdf.as_ref().unwrap().field().sample(&Point3::new(x, 0.0, z)).distance
    }

    /// With the pick camera, the mirrored back loses what that camera saw
    /// through: an L's riser mirrored to the near end of its base stands
    /// where the camera saw the base's top behind it, and goes; the real
    /// riser stays. A box's mirrored back lies behind its seen faces and is
    /// kept whole.
    #[test]
    fn the_mirrored_back_loses_what_the_camera_saw_through() {
        let eye = Point3::new(-0.5, 0.0, 0.6);
        let model = |boxes: &[([f64; 3], [f64; 3])], object_camera: Option<Point3<f64>>| {
            cast_model(eye, boxes, object_camera, &SceneOptions::default())
        };
        let l = [([-0.1, -0.03, 0.0], [0.1, 0.03, 0.03]), ([0.07, -0.03, 0.0], [0.1, 0.03, 0.15])];
        let (mirrored, carved) = (model(&l, None), model(&l, Some(eye)));
        // The phantom riser (x ≈ −0.085) is in the mirrored model only.
        assert!(at(&mirrored, -0.085, 0.1) < 0.0, "{}", at(&mirrored, -0.085, 0.1));
        assert!(at(&carved, -0.085, 0.1) > 0.01, "{}", at(&carved, -0.085, 0.1));
        // The real riser and the base are in both.
        for m in [&mirrored, &carved] {
            assert!(at(m, 0.085, 0.1) < 0.0, "{}", at(m, 0.085, 0.1));
            assert!(at(m, 0.0, 0.015) < 0.0, "{}", at(m, 0.0, 0.015));
        }
        // Nor are any of its collision points there.
        let phantom = |m: &SceneModel| m.object.points.iter().filter(|p| p.x < -0.065 && p.z > 0.05).count();
        assert!(phantom(&mirrored) > 0);
        assert_eq!(phantom(&carved), 0);
        // A box: the mirrored back (its unseen +x half) is kept.
        let b = [([-0.04, -0.04, 0.0], [0.04, 0.04, 0.12])];
        let (mirrored, carved) = (model(&b, None), model(&b, Some(eye)));
        assert_eq!(carved.object.points, mirrored.object.points);
        assert!(at(&carved, 0.03, 0.06) < 0.0, "{}", at(&carved, 0.03, 0.06));
    }

    /// With the pick camera, an L seen riser-first gets the part of its
    /// base the riser hides (bracketed by the riser and the base's top
    /// seen beyond the shadow); a box and an L seen base-first get nothing
    /// from the fill.
    #[test]
    fn the_objects_self_shadow_between_seen_parts_is_filled() {
        let eye = Point3::new(-0.5, 0.0, 0.6);
        let model = |boxes: &[([f64; 3], [f64; 3])], fill_shadow: bool| {
            cast_model(eye, boxes, Some(eye), &SceneOptions { fill_shadow, ..SceneOptions::default() })
        };
        // The riser's top edge (x = −0.07, z = 0.15) shades the base's top
        // (z = 0.03) from the camera up to x ≈ 0.045.
        let riser_first = [([-0.1, -0.03, 0.0], [0.1, 0.03, 0.03]), ([-0.1, -0.03, 0.0], [-0.07, 0.03, 0.15])];
        let (open, filled) = (model(&riser_first, false), model(&riser_first, true));
        for x in [-0.02, 0.0, 0.02] {
            assert!(at(&open, x, 0.015) > 0.005, "x {x}: {}", at(&open, x, 0.015));
            assert!(at(&filled, x, 0.015) < 0.0, "x {x}: {}", at(&filled, x, 0.015));
        }
        // Nothing above the base: the fill stops at the lower of the two sides.
        assert!(at(&filled, 0.0, 0.06) > 0.02, "{}", at(&filled, 0.0, 0.06));
        let hidden = |m: &SceneModel| m.object.points.iter().filter(|p| p.x.abs() < 0.03 && p.z < 0.04).count();
        assert!(hidden(&filled) > hidden(&open), "{} {}", hidden(&filled), hidden(&open));
        // Seen base-first, and a box: the same model either way.
        let base_first = [([-0.1, -0.03, 0.0], [0.1, 0.03, 0.03]), ([0.07, -0.03, 0.0], [0.1, 0.03, 0.15])];
        let cube = [([-0.04, -0.04, 0.0], [0.04, 0.04, 0.12])];
        for boxes in [&base_first[..], &cube[..]] {
            assert_eq!(model(boxes, true).object.points, model(boxes, false).object.points);
        }
    }

    /// With the place camera, what an L in the clutter hides behind its
    /// riser is solid in the place SDF, where the hidden run is no longer
    /// than `place_shadow_max_gap`; the table the camera sees between two
    /// boxes stays free; a lone box's clutter is unchanged.
    #[test]
    fn the_clutters_shadow_between_seen_parts_is_filled() {
        let eye = Point3::new(-0.5, 0.0, 0.6);
        let model = |boxes: &[([f64; 3], [f64; 3])], fill_place_shadow: bool, place_shadow_max_gap: f64| {
            let (clutter, table) = cast(eye, boxes);
            let scene = Scene {
                camera: Some(eye),
                ..Scene::new(
                    can(0.0, -0.5, 0.03, 0.1),
                    clutter.into_iter().chain(table).collect(),
                    Table { min: [-0.3, -0.3], max: [0.3, 0.3], z: 0.0 },
                )
            };
            let opts = SceneOptions { fill_place_shadow, place_shadow_max_gap, ..SceneOptions::default() };
            SceneModel::build(&scene, &opts).unwrap()
        };
        let place = |m: &SceneModel, x: f64, z: f64| {
            m.place_sdf.as_ref().unwrap().field().sample(&Point3::new(x, 0.0, z)).distance
        };
        // The riser's top edge (x = −0.07, z = 0.09) shades the base's top
        // (z = 0.03) up to x ≈ −0.02: a hidden run of about 5 cm.
        let riser_first = [([-0.1, -0.03, 0.0], [0.1, 0.03, 0.03]), ([-0.1, -0.03, 0.0], [-0.07, 0.03, 0.09])];
        let gap = SceneOptions::default().place_shadow_max_gap;
        let (open, filled, short) =
            (model(&riser_first, false, gap), model(&riser_first, true, gap), model(&riser_first, true, 0.03));
        for x in [-0.045, -0.035] {
            assert!(place(&open, x, 0.015) > 0.005, "x {x}: {}", place(&open, x, 0.015));
            assert!(place(&filled, x, 0.015) < 0.0, "x {x}: {}", place(&filled, x, 0.015));
            assert!(place(&short, x, 0.015) > 0.005, "x {x}: {}", place(&short, x, 0.015));
        }
        assert_eq!(filled.seen_clutter, open.clutter.len());
        // Two boxes with the table seen between them: with every run filled,
        // the gap the camera saw stays free.
        let two = [([-0.15, -0.03, 0.0], [-0.1, 0.03, 0.06]), ([0.05, -0.03, 0.0], [0.1, 0.03, 0.06])];
        let filled = model(&two, true, f64::INFINITY);
        assert!(place(&filled, 0.0, 0.01) > 0.02, "{}", place(&filled, 0.0, 0.01));
        let cube = [([-0.04, -0.04, 0.0], [0.04, 0.04, 0.12])];
        assert_eq!(model(&cube, true, f64::INFINITY).clutter, model(&cube, false, gap).clutter);
    }

    /// With instance labels, only an object's shadow on itself is filled:
    /// the hidden table between a tall box and a low one behind it stays
    /// free (filled without labels), while an L labelled as one object
    /// gets its hidden base as without labels. Labels that do not match
    /// the place cloud are an error.
    #[test]
    fn with_instance_labels_only_an_objects_own_shadow_is_filled() {
        let eye = Point3::new(-0.5, 0.0, 0.6);
        // `objects[b]`: the label of box b's points (the table's are 0).
        let scene = |boxes: &[([f64; 3], [f64; 3])], objects: Option<&[u32]>| {
            let (clutter, table) = cast_labelled(eye, boxes);
            let labels = objects.map(|o| clutter.iter().map(|(_, b)| o[*b]).chain(table.iter().map(|_| 0)).collect());
            Scene {
                object: can(0.0, -0.5, 0.03, 0.1),
                place: clutter.into_iter().map(|(p, _)| p).chain(table).collect(),
                grasp: None,
                table: Table { min: [-0.3, -0.3], max: [0.3, 0.3], z: 0.0 },
                camera: Some(eye),
                grasp_camera: None,
                object_camera: None,
                place_labels: labels,
            }
        };
        let model = |boxes: &[([f64; 3], [f64; 3])], objects: Option<&[u32]>| {
            SceneModel::build(
                &scene(boxes, objects),
                &SceneOptions { fill_place_shadow: true, ..SceneOptions::default() },
            )
        };
        let place = |m: &SceneModel, x: f64, z: f64| {
            m.place_sdf.as_ref().unwrap().field().sample(&Point3::new(x, 0.0, z)).distance
        };
        // The tall box's top edge (x = −0.12, z = 0.12) hides the table up
        // to the low box's top (z = 0.04), seen from x ≈ −0.057.
        let two = [([-0.15, -0.03, 0.0], [-0.12, 0.03, 0.12]), ([-0.06, -0.03, 0.0], [0.0, 0.03, 0.04])];
        let (one, apart) = (model(&two, None).unwrap(), model(&two, Some(&[1, 2])).unwrap());
        assert!(place(&one, -0.08, 0.015) < 0.0, "{}", place(&one, -0.08, 0.015));
        assert!(place(&apart, -0.08, 0.015) > 0.01, "{}", place(&apart, -0.08, 0.015));
        // An L, riser first: its two boxes are one object.
        let l = [([-0.1, -0.03, 0.0], [0.1, 0.03, 0.03]), ([-0.1, -0.03, 0.0], [-0.07, 0.03, 0.09])];
        let (plain, labelled) = (model(&l, None).unwrap(), model(&l, Some(&[1, 1])).unwrap());
        assert!(place(&labelled, -0.04, 0.015) < 0.0, "{}", place(&labelled, -0.04, 0.015));
        assert_eq!(labelled.clutter, plain.clutter);
        let wrong = Scene { place_labels: Some(vec![1; 10]), ..scene(&l, None) };
        let e = SceneModel::build(&wrong, &SceneOptions::default()).unwrap_err();
        assert!(e.to_string().contains("instance labels (one per point)"), "{e}");
    }
}
