//! Collision spheres and surface points of links, with their Jacobians.
//!
//! **Coverage rule.** Each primitive is cut into cells and each cell gets
//! its circumscribed sphere, so every point of the primitive lies inside
//! some sphere (conservative: spheres may stick out by up to the cell's
//! half-diagonal). Boxes are cut into near-cubic cells whose edge is at most
//! the box's smallest extent; cylinders (and capsules' cylindrical parts)
//! into slabs of height at most the radius, each covered by a sphere of
//! radius `√(R² + (h/2)²)` on the axis, plus the capsule's end spheres.
//! STL meshes are covered through their bounding box (so the spheres cover
//! the mesh, generously for non-box shapes); other mesh formats, and any
//! link whose spheres should be hand-made, take them from a sidecar
//! ([`parse_sphere_sidecar`], passed to [`SphereSet::new`] as overrides).

use std::collections::HashMap;

use nalgebra::{Isometry3, Point3, Vector3};

use super::chain::Chain;
use super::model::{Geometry, RobotModel};
use crate::{Error, Result};

/// The most cells along one axis of a shape: a flat box (a plate, or one of
/// zero thickness) or a thin cylinder gets fewer, larger spheres, still
/// covering it.
const MAX_CELLS: f64 = 64.0;

/// Spheres `(centre, radius)` in the link frame covering a link's shapes.
pub fn cover(shapes: &[(Isometry3<f64>, Geometry)], link: &str) -> Result<Vec<(Point3<f64>, f64)>> {
    let mut out = Vec::new();
    for (x, g) in shapes {
        let sizes: Vec<f64> = match g {
            Geometry::Sphere { radius } => vec![*radius],
            Geometry::Box { half_extents } => half_extents.iter().copied().collect(),
            Geometry::Cylinder { radius, length } | Geometry::Capsule { radius, length } => vec![*radius, *length],
            Geometry::Mesh { .. } => vec![],
        };
        if !sizes.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return Err(Error::InvalidInput(format!(
                "link '{link}': a collision shape's sizes must be finite and ≥ 0, got {sizes:?}"
            )));
        }
        match *g {
            Geometry::Sphere { radius } => out.push((x * Point3::origin(), radius)),
            Geometry::Box { half_extents: h } if h.max() == 0.0 => out.push((x * Point3::origin(), 0.0)),
            Geometry::Box { half_extents: h } => {
                let edge = (2.0 * h.min()).max(2.0 * h.max() / MAX_CELLS);
                let n = h.map(|v| ((2.0 * v / edge - 1e-9).ceil() as usize).max(1));
                let cell = Vector3::new(2.0 * h.x / n.x as f64, 2.0 * h.y / n.y as f64, 2.0 * h.z / n.z as f64);
                let r = 0.5 * cell.norm();
                for i in 0..n.x {
                    for j in 0..n.y {
                        for k in 0..n.z {
                            let c =
                                -h + cell.component_mul(&Vector3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5));
                            out.push((x * Point3::from(c), r));
                        }
                    }
                }
            }
            Geometry::Cylinder { radius, length } | Geometry::Capsule { radius, length } => {
                let n = ((length / radius - 1e-9).ceil().min(MAX_CELLS) as usize).max(1);
                let h = length / n as f64;
                let r = (radius * radius + 0.25 * h * h).sqrt();
                for k in 0..n {
                    out.push((x * Point3::new(0.0, 0.0, -0.5 * length + (k as f64 + 0.5) * h), r));
                }
                if matches!(g, Geometry::Capsule { .. }) {
                    out.push((x * Point3::new(0.0, 0.0, -0.5 * length), radius));
                    out.push((x * Point3::new(0.0, 0.0, 0.5 * length), radius));
                }
            }
            Geometry::Mesh { ref path, scale } => {
                // Cover the mesh's bounding box (in the mesh frame) by the box rule.
                let (lo, hi) = mesh_bounds(path, link)?;
                let (lo, hi) = (lo.component_mul(&scale), hi.component_mul(&scale));
                let (lo, hi) = (lo.inf(&hi), lo.sup(&hi));
                let half = ((hi - lo) * 0.5).map(|v| v.max(1e-6));
                let centre = nalgebra::Translation3::from((lo + hi) * 0.5);
                let boxed = [(x * centre, Geometry::Box { half_extents: half })];
                out.extend(cover(&boxed, link)?);
            }
        }
    }
    Ok(out)
}

/// Bounding box of an STL mesh's vertices (metres, unscaled).
fn mesh_bounds(path: &std::path::Path, link: &str) -> Result<(Vector3<f64>, Vector3<f64>)> {
    let file = path.display().to_string();
    let element = format!("link '{link}' mesh");
    let is_stl = path.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("stl"));
    if !is_stl {
        return Err(Error::urdf(&file, &element, "only STL meshes are read; give this link's spheres in a sidecar"));
    }
    let mut reader = std::fs::File::open(path).map_err(|e| Error::urdf(&file, &element, e))?;
    let mesh = stl_io::read_stl(&mut reader).map_err(|e| Error::urdf(&file, &element, e))?;
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for v in &mesh.vertices {
        let p = Vector3::new(v.0[0] as f64, v.0[1] as f64, v.0[2] as f64);
        lo = lo.inf(&p);
        hi = hi.sup(&p);
    }
    if mesh.vertices.is_empty() || !lo.iter().chain(hi.iter()).all(|v| v.is_finite()) {
        return Err(Error::urdf(&file, &element, "the mesh has no (finite) vertices"));
    }
    Ok((lo, hi))
}

/// Reads a sphere sidecar: a JSON object mapping link names to lists of
/// `[x, y, z, radius]` in the link frame (metres), e.g.
/// `{"iiwa_link_7": [[0, 0, 0.05, 0.06]]}`; its links override generated spheres.
pub fn parse_sphere_sidecar(json: &str) -> Result<HashMap<String, Vec<[f64; 4]>>> {
    let map: HashMap<String, Vec<[f64; 4]>> =
        serde_json::from_str(json).map_err(|e| Error::urdf("sphere sidecar", "json", e))?;
    for (link, spheres) in &map {
        if let Some(s) = spheres.iter().find(|s| !s.iter().all(|v| v.is_finite()) || s[3] <= 0.0) {
            return Err(Error::urdf("sphere sidecar", &format!("link '{link}'"), format!("bad sphere {s:?}")));
        }
    }
    Ok(map)
}

/// Points fixed on links of a robot's tree, moved by the union of the
/// variables of the chains from one base link to several tip links (the
/// arm and each finger): one variable vector for the whole hand-arm.
#[derive(Clone, Debug)]
pub struct TreePoints {
    names: Vec<String>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    /// Each chain, and the index in the union of each of its variables.
    chains: Vec<(Chain, Vec<usize>)>,
    /// (chain, frame, point in that link's frame)
    points: Vec<(usize, usize, Point3<f64>)>,
}

impl TreePoints {
    /// Points on the links between `base` and each of `tips`:
    /// `points_of(link)` gives each link's points in its frame; a link on
    /// several paths is taken once.
    pub fn new(
        model: &RobotModel,
        base: &str,
        tips: &[&str],
        mut points_of: impl FnMut(&super::model::Link) -> Result<Vec<Point3<f64>>>,
    ) -> Result<Self> {
        let (mut names, mut lower, mut upper): (Vec<String>, Vec<f64>, Vec<f64>) = (vec![], vec![], vec![]);
        let mut chains = Vec::new();
        let mut points = Vec::new();
        let mut seen = vec![false; model.links.len()];
        for tip in tips {
            let chain = Chain::new(model, base, tip)?;
            let map: Vec<usize> = chain
                .joint_names()
                .iter()
                .enumerate()
                .map(|(v, name)| {
                    names.iter().position(|n| n == name).unwrap_or_else(|| {
                        names.push(name.clone());
                        lower.push(chain.lower()[v]);
                        upper.push(chain.upper()[v]);
                        names.len() - 1
                    })
                })
                .collect();
            for k in 0..chain.len() {
                let link = chain.link_of_frame(k);
                if !std::mem::replace(&mut seen[link], true) {
                    points.extend(points_of(&model.links[link])?.into_iter().map(|p| (chains.len(), k, p)));
                }
            }
            chains.push((chain, map));
        }
        Ok(Self { names, lower, upper, chains, points })
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when there are no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Names of the variables, in order: the first chain's, then each
    /// further chain's new ones.
    pub fn joint_names(&self) -> &[String] {
        &self.names
    }

    /// Lower limits of the variables.
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }

    /// Upper limits of the variables.
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }

    /// Positions in the base frame, and per point its 3 × dof Jacobian
    /// (row-major, consecutive per point), for the variable vector `q`.
    pub fn eval(&self, q: &[f64], positions: &mut [Point3<f64>], jacobians: &mut [f64]) -> Result<()> {
        let n = self.names.len();
        if q.len() != n {
            return Err(Error::SizeMismatch { what: "joint vector".into(), expected: n, got: q.len() });
        }
        if positions.len() != self.len() {
            return Err(Error::SizeMismatch {
                what: "point positions".into(),
                expected: self.len(),
                got: positions.len(),
            });
        }
        if jacobians.len() != self.len() * 3 * n {
            return Err(Error::SizeMismatch {
                what: "point Jacobians".into(),
                expected: self.len() * 3 * n,
                got: jacobians.len(),
            });
        }
        jacobians.fill(0.0);
        let mut frames: Vec<Isometry3<f64>> = Vec::new();
        let mut axes = Vec::new();
        let mut qc = Vec::new();
        let mut current = usize::MAX;
        for (i, &(c, k, p)) in self.points.iter().enumerate() {
            let (chain, map) = &self.chains[c];
            if c != current {
                // Points are grouped by chain: one FK and one axis pass per chain.
                qc.clear();
                qc.extend(map.iter().map(|&v| q[v]));
                frames.resize(chain.len(), Isometry3::identity());
                chain.fk(&qc, &mut frames[..chain.len()])?;
                chain.axes(&frames[..chain.len()], &mut axes);
                current = c;
            }
            positions[i] = frames[k] * p;
            let row = &mut jacobians[i * 3 * n..(i + 1) * 3 * n];
            for a in axes[..=k].iter().flatten() {
                let v = a.point_velocity(&positions[i]) * a.multiplier;
                let u = map[a.var];
                for r in 0..3 {
                    row[r * n + u] += v[r];
                }
            }
        }
        Ok(())
    }
}

/// Collision spheres of the links between a base and several tips, as
/// [`TreePoints`] (the centres) with radii.
#[derive(Clone, Debug)]
pub struct SphereSet {
    /// The sphere centres, with their Jacobians.
    pub centers: TreePoints,
    /// Radii (metres), in the order of the centres.
    pub radii: Vec<f64>,
}

impl SphereSet {
    /// Spheres covering the links between `base` and each of `tips`,
    /// generated by [`cover`] unless `overrides` names the link
    /// (`[x, y, z, radius]` in the link frame, metres).
    pub fn new(
        model: &RobotModel,
        base: &str,
        tips: &[&str],
        overrides: &HashMap<String, Vec<[f64; 4]>>,
    ) -> Result<Self> {
        let mut radii = Vec::new();
        let centers = TreePoints::new(model, base, tips, |link| {
            let list = match overrides.get(&link.name) {
                Some(given) => given.iter().map(|s| (Point3::new(s[0], s[1], s[2]), s[3])).collect(),
                None => cover(&link.collision, &link.name)?,
            };
            radii.extend(list.iter().map(|s| s.1));
            Ok(list.into_iter().map(|s| s.0).collect())
        })?;
        Ok(Self { centers, radii })
    }
}

/// Points sampled on the surfaces of a link's primitives, about `spacing`
/// apart (metres), in the link frame: box faces on a grid, cylinder sides
/// on rings (and a point at the centre of each end), spheres on latitude
/// rings. Meshes get none.
///
/// # Errors
/// [`Error::InvalidInput`] for a `spacing` that is not finite and > 0, or
/// so fine that a dimension of a shape would take more than 10⁴ points.
pub fn surface_points(shapes: &[(Isometry3<f64>, Geometry)], spacing: f64) -> Result<Vec<Point3<f64>>> {
    const MAX_STEPS: f64 = 1e4;
    if !(spacing.is_finite() && spacing > 0.0) {
        return Err(Error::InvalidInput(format!("surface point spacing must be finite and > 0, got {spacing}")));
    }
    let widest = shapes
        .iter()
        .map(|(_, g)| match *g {
            Geometry::Box { half_extents: h } => 2.0 * h.max(),
            Geometry::Cylinder { radius, length } | Geometry::Capsule { radius, length } => {
                length.max(std::f64::consts::TAU * radius)
            }
            Geometry::Sphere { radius } => std::f64::consts::TAU * radius,
            Geometry::Mesh { .. } => 0.0,
        })
        .fold(0.0, f64::max);
    if widest / spacing > MAX_STEPS {
        return Err(Error::InvalidInput(format!(
            "surface point spacing {spacing} m is too fine for shapes {widest} m across (more than {MAX_STEPS:.0e} \
             points along one of them)"
        )));
    }
    let steps = |len: f64| ((len / spacing).ceil() as usize).max(1);
    let mut out = Vec::new();
    for (x, g) in shapes {
        match *g {
            Geometry::Box { half_extents: h } => {
                for axis in 0..3 {
                    let (b, c) = ((axis + 1) % 3, (axis + 2) % 3);
                    let (nb, nc) = (steps(2.0 * h[b]), steps(2.0 * h[c]));
                    for side in [-1.0, 1.0] {
                        for i in 0..nb {
                            for j in 0..nc {
                                let mut p = Vector3::zeros();
                                p[axis] = side * h[axis];
                                p[b] = -h[b] + 2.0 * h[b] * (i as f64 + 0.5) / nb as f64;
                                p[c] = -h[c] + 2.0 * h[c] * (j as f64 + 0.5) / nc as f64;
                                out.push(x * Point3::from(p));
                            }
                        }
                    }
                }
            }
            Geometry::Cylinder { radius, length } | Geometry::Capsule { radius, length } => {
                let (nz, na) = (steps(length), steps(std::f64::consts::TAU * radius));
                for k in 0..nz {
                    let z = -0.5 * length + length * (k as f64 + 0.5) / nz as f64;
                    for a in 0..na {
                        let t = std::f64::consts::TAU * a as f64 / na as f64;
                        out.push(x * Point3::new(radius * t.cos(), radius * t.sin(), z));
                    }
                }
                for z in [-0.5 * length, 0.5 * length] {
                    out.push(x * Point3::new(0.0, 0.0, z));
                }
            }
            Geometry::Sphere { radius } => {
                let rings = steps(std::f64::consts::PI * radius);
                for i in 0..rings {
                    let phi = std::f64::consts::PI * (i as f64 + 0.5) / rings as f64;
                    let na = steps(std::f64::consts::TAU * radius * phi.sin());
                    for a in 0..na {
                        let t = std::f64::consts::TAU * a as f64 / na as f64;
                        out.push(
                            x * Point3::new(
                                radius * phi.sin() * t.cos(),
                                radius * phi.sin() * t.sin(),
                                radius * phi.cos(),
                            ),
                        );
                    }
                }
            }
            Geometry::Mesh { .. } => {}
        }
    }
    Ok(out)
}
