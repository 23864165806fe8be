//! `jpp.Sdf`: jpp-sdf's exact, incrementally updated signed distance field.

use std::sync::{PoisonError, RwLock, RwLockReadGuard, RwLockWriteGuard};

use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays;
use crate::errors::{invalid, to_py, whole};
use jpp_core::sdf::{self, Fill, Grid, Update};

/// A signed distance field (metres) built from point-cloud occupancy on a
/// voxel grid: positive outside obstacles, negative inside, clamped to
/// ± `truncation`. Occupancy is counted per voxel, so `add` and `remove`
/// of the same points are exact inverses and cheap (only voxels near those
/// that flipped are recomputed).
///
/// Safe to share between threads: queries run in parallel with each other,
/// an update waits for them (and they for it).
#[pyclass(module = "jpp._jpp", frozen)]
pub struct Sdf {
    state: RwLock<State>,
    fill: Fill,
    drop_non_finite: bool,
}

struct State {
    sdf: sdf::Sdf,
    last: Update,
}

/// The fill named `name`, and a warning for each argument given that it
/// does not use.
fn fill_of(
    name: &str,
    camera: Option<[f64; 3]>,
    thickness: Option<f64>,
    table_z: Option<f64>,
) -> PyResult<(Fill, Vec<String>)> {
    let given_thickness = thickness.is_some();
    let thickness = thickness.unwrap_or(Fill::DEFAULT_THICKNESS);
    let fill = match name {
        "none" | "surface" => Fill::Surface,
        "occlusion" => Fill::Occlusion {
            camera: camera.ok_or_else(|| invalid("fill='occlusion' needs camera=(x, y, z)"))?.into(),
            thickness,
        },
        "support" => Fill::Support { table_z: table_z.ok_or_else(|| invalid("fill='support' needs table_z"))? },
        "tabletop" => Fill::Tabletop {
            camera: camera.ok_or_else(|| invalid("fill='tabletop' needs camera=(x, y, z)"))?.into(),
            thickness,
            table_z: table_z.ok_or_else(|| invalid("fill='tabletop' needs table_z"))?,
        },
        other => {
            return Err(invalid(format!("unknown fill '{other}': expected none, occlusion, support or tabletop")));
        }
    };
    fill.validate().map_err(|e| invalid(e.to_string()))?;
    let mut ignored = vec![];
    if !fill.uses_camera() && camera.is_some() {
        ignored.push("camera is used by fill='occlusion' and 'tabletop' only; it is ignored here");
    }
    if !fill.uses_camera() && given_thickness {
        ignored.push("thickness is used by fill='occlusion' and 'tabletop' only; it is ignored here");
    }
    if !fill.uses_table() && table_z.is_some() {
        ignored.push("table_z is used by fill='support' and 'tabletop' only; it is ignored here");
    }
    Ok((fill, ignored.into_iter().map(String::from).collect()))
}

fn update_dict<'py>(py: Python<'py>, u: &Update) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("used", u.points.used)?;
    d.set_item("non_finite", u.points.non_finite)?;
    d.set_item("outside", u.points.outside)?;
    d.set_item("flipped", u.flipped)?;
    d.set_item("recomputed_voxels", u.recomputed.map_or(0, |b| b.len()))?;
    Ok(d)
}

/// Distances (N,) and gradients (N, 3).
type Samples<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray2<f64>>);

impl Sdf {
    fn read(&self) -> RwLockReadGuard<'_, State> {
        self.state.read().unwrap_or_else(PoisonError::into_inner)
    }

    /// Voxel (i, j, k), checked against the grid.
    fn voxel(&self, i: i128, j: i128, k: i128) -> PyResult<[usize; 3]> {
        let dims = self.read().sdf.grid().dims();
        let inside = |v: i128, n: usize| usize::try_from(v).ok().filter(|v| *v < n);
        match (inside(i, dims[0]), inside(j, dims[1]), inside(k, dims[2])) {
            (Some(i), Some(j), Some(k)) => Ok([i, j, k]),
            _ => Err(invalid(format!("voxel ({i}, {j}, {k}) is outside the grid of {dims:?}"))),
        }
    }

    fn write(&self) -> RwLockWriteGuard<'_, State> {
        self.state.write().unwrap_or_else(PoisonError::into_inner)
    }

    /// Adds or removes points, without the GIL; the field is unchanged on error.
    fn update<'py>(&self, py: Python<'py>, points: &Bound<'py, PyAny>, add: bool) -> PyResult<Bound<'py, PyDict>> {
        let fill = self.fill;
        let last = arrays::with_points(points, "points", !self.drop_non_finite, |pts| {
            py.detach(|| {
                let mut st = self.write();
                let u = if add { st.sdf.add_points(pts, &fill) } else { st.sdf.remove_points(pts, &fill) }?;
                st.last = u;
                Ok::<_, sdf::Error>(u)
            })
        })?
        .map_err(|e| to_py(e.into()))?;
        update_dict(py, &last)
    }
}

#[pymethods]
impl Sdf {
    /// Builds the field of `points` ((N, 3), metres) on the grid spanning
    /// `bounds = (min_xyz, max_xyz)` with cubic voxels of `voxel_size`.
    ///
    /// `fill` marks voxels beyond the seen surface as occupied: `"none"`
    /// (the surface only), `"occlusion"` (up to `thickness`, default 3 cm,
    /// behind the surface as seen from `camera`), `"support"` (down to the
    /// plane `z = table_z`) or `"tabletop"` (both: behind the surface, and
    /// down to the table under that); an argument the fill does not use
    /// raises a `UserWarning`. A NaN or infinite point is an error unless
    /// `drop_non_finite=True`, which drops (and counts) them, as a depth
    /// camera's missing returns; points outside the grid are dropped and
    /// counted in `last_update`. A grid of more than `max_voxels` voxels is
    /// refused before anything is allocated. A voxel holds about 28 bytes
    /// (distance and gradient, count, distance, transform buffer), so the
    /// default of 20 million, as for `jpp sdf`, is about 0.6 GB: a 0.8 m
    /// cube at 3 mm.
    #[staticmethod]
    #[pyo3(signature = (points, voxel_size, bounds, truncation=0.1, fill="none", camera=None, thickness=None, table_z=None, drop_non_finite=false, max_voxels=20_000_000))]
    #[allow(clippy::too_many_arguments)]
    fn from_cloud(
        py: Python<'_>,
        points: &Bound<'_, PyAny>,
        voxel_size: f64,
        bounds: &Bound<'_, PyAny>,
        truncation: f64,
        fill: &str,
        camera: Option<Bound<'_, PyAny>>,
        thickness: Option<f64>,
        table_z: Option<f64>,
        drop_non_finite: bool,
        max_voxels: i128,
    ) -> PyResult<Self> {
        let max_voxels: usize = whole(max_voxels, "max_voxels")?;
        let b = arrays::bounds(bounds)?;
        let camera = camera.map(|c| arrays::fixed::<3>(&c, "camera")).transpose()?;
        let (fill, ignored) = fill_of(fill, camera, thickness, table_z)?;
        for w in ignored {
            PyErr::warn(py, &py.get_type::<pyo3::exceptions::PyUserWarning>(), &std::ffi::CString::new(w)?, 1)?;
        }
        let (lo, hi) = (nalgebra::Point3::from(b[0]), nalgebra::Point3::from(b[1]));
        let grid = Grid::from_bounds(lo, hi, voxel_size).map_err(|e| to_py(e.into()))?;
        if grid.len() > max_voxels {
            return Err(invalid(format!(
                "a grid of {:?} voxels ({}) is over max_voxels ({max_voxels}): coarsen voxel_size, shrink bounds \
                 or raise max_voxels (about 28 bytes a voxel)",
                grid.dims(),
                grid.len()
            )));
        }
        let (inner, update) = arrays::with_points(points, "points", !drop_non_finite, |pts| {
            py.detach(|| sdf::Sdf::from_points(grid, truncation, pts, &fill))
        })?
        .map_err(|e| to_py(e.into()))?;
        Ok(Self { state: RwLock::new(State { sdf: inner, last: update }), fill, drop_non_finite })
    }

    /// Distances `(N,)` and gradients `(N, 3)` at `points` ((N, 3)),
    /// trilinearly interpolated. Beyond the grid the world is free: the
    /// distance grows with the distance to the grid, up to the truncation.
    /// `gradient="blended"` interpolates the voxels' finite-difference
    /// gradients (continuous across voxels; what the planner uses);
    /// `"slope"` is the derivative of the interpolated distance itself
    /// (exact for the distance returned, jumping at voxel faces).
    #[pyo3(signature = (points, gradient="blended"))]
    fn query<'py>(&self, py: Python<'py>, points: &Bound<'py, PyAny>, gradient: &str) -> PyResult<Samples<'py>> {
        let kind = match gradient {
            "blended" => sdf::Gradient::Blended,
            "slope" => sdf::Gradient::Slope,
            other => return Err(invalid(format!("unknown gradient '{other}': expected blended or slope"))),
        };
        let samples = arrays::with_points(points, "points", true, |pts| {
            py.detach(|| self.read().sdf.field().sample_all_with(pts, kind))
        })?;
        let d = Array1::from_iter(samples.iter().map(|s| s.distance));
        let g = Array2::from_shape_fn((samples.len(), 3), |(i, j)| samples[i].gradient[j]);
        Ok((d.into_pyarray(py), g.into_pyarray(py)))
    }

    /// Adds points (with the field's fill) and updates the distances
    /// around the voxels that became occupied. Returns what happened:
    /// `used`, `non_finite`, `outside`, `flipped`, `recomputed_voxels`.
    fn add<'py>(&self, py: Python<'py>, points: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
        self.update(py, points, true)
    }

    /// Removes points added earlier (the same points: removing what is not
    /// there is an error and changes nothing).
    fn remove<'py>(&self, py: Python<'py>, points: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyDict>> {
        self.update(py, points, false)
    }

    /// The voxel distances as an array of shape `dims` (x, y, z), metres.
    fn distances<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let st = self.read();
        let (grid, d) = (st.sdf.grid(), st.sdf.distances());
        let [nx, ny, nz] = grid.dims();
        let a = Array3::from_shape_fn((nx, ny, nz), |(i, j, k)| f64::from(d[grid.index([i, j, k])]));
        Ok(a.into_pyarray(py))
    }

    /// Centre of voxel (i, j, k) (metres).
    fn voxel_center(&self, i: i128, j: i128, k: i128) -> PyResult<[f64; 3]> {
        let v = self.voxel(i, j, k)?;
        let c = self.read().sdf.grid().voxel_center(v);
        Ok([c.x, c.y, c.z])
    }

    /// Whether voxel (i, j, k) is occupied.
    fn is_occupied(&self, i: i128, j: i128, k: i128) -> PyResult<bool> {
        let v = self.voxel(i, j, k)?;
        Ok(self.read().sdf.is_occupied(v))
    }

    /// What the last build, `add` or `remove` did with its points (as they return).
    #[getter]
    fn last_update<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        update_dict(py, &self.read().last)
    }

    /// Voxel size (metres).
    #[getter]
    fn voxel_size(&self) -> f64 {
        self.read().sdf.grid().voxel_size()
    }

    /// Voxels along x, y, z.
    #[getter]
    fn dims(&self) -> [usize; 3] {
        self.read().sdf.grid().dims()
    }

    /// Lower corner of the grid (metres).
    #[getter]
    fn min(&self) -> [f64; 3] {
        let p = self.read().sdf.grid().min();
        [p.x, p.y, p.z]
    }

    /// Upper corner of the grid (metres).
    #[getter]
    fn max(&self) -> [f64; 3] {
        let p = self.read().sdf.grid().max();
        [p.x, p.y, p.z]
    }

    /// Distances are clamped to ± this (metres).
    #[getter]
    fn truncation(&self) -> f64 {
        self.read().sdf.truncation()
    }

    /// The fill mode: `none`, `occlusion`, `support` or `tabletop`.
    #[getter]
    fn fill(&self) -> &'static str {
        self.fill.name()
    }

    /// Occupied voxels (counted on all cores, without the GIL).
    #[getter]
    fn occupied_voxels(&self, py: Python<'_>) -> usize {
        py.detach(|| self.read().sdf.occupied_voxels())
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        format!(
            "Sdf(dims={:?}, voxel_size={}, fill='{}', occupied={})",
            self.dims(),
            self.voxel_size(),
            self.fill(),
            self.occupied_voxels(py)
        )
    }
}
