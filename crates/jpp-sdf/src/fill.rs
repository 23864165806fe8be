//! How a partial-view cloud becomes occupancy: the four fill modes.
//!
//! A depth camera sees only the surfaces that face it, so the voxels holding
//! observed points are a thin shell with nothing behind it. Treating the
//! unseen back of an object as free space lets an optimiser push a hand or
//! another object *through* it. The fill modes say what else to mark solid:
//!
//! - [`Fill::Surface`] (`none` on the command line): only the voxels that
//!   hold points. Right for clouds that are complete (fused from many views,
//!   or sampled from a model).
//! - [`Fill::Occlusion`]: each surface voxel also occupies the voxels behind
//!   it along the camera ray through its centre, up to `thickness` metres:
//!   the unknown space right behind a seen surface counts as solid. Right for
//!   a single depth view of a cluttered scene: it needs only the camera
//!   origin, and it hides no free space farther than `thickness` behind a
//!   surface.
//! - [`Fill::Support`]: each surface voxel also occupies its column down to
//!   the table plane, as if everything stood on the table. Right for a
//!   tabletop object whose underside the camera cannot see (the object being
//!   placed); wrong for overhangs (a mug handle, a lid), which it fills in.
//! - [`Fill::Tabletop`]: both: the voxels behind each surface voxel along
//!   the camera ray up to `thickness`, and under every one of them its
//!   column down to the table. Right for a single depth view of objects
//!   standing on a table (the planner's place and grasp scenes, when it is
//!   given their cameras; else it uses the support fill): their unseen backs
//!   are solid, and, unlike the occlusion fill alone, whose ray shadows
//!   slant down and away from the camera, the solid has no overhang that a
//!   vertical descent onto the table would cut through.
//!
//! A fill is a function of the surface *voxel*, not of the exact point, so
//! that adding and removing clouds is exactly additive (see [`crate::Sdf`]).

use nalgebra::Point3;

use crate::{Error, Grid, Result};

/// How observed points become occupied voxels. See the [module docs](crate::fill).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Fill {
    /// Only voxels that hold points (`none`).
    Surface,
    /// Voxels behind each surface voxel, seen from `camera`, up to
    /// `thickness` metres along the ray through the voxel centre.
    Occlusion {
        /// Camera origin in world coordinates (metres).
        camera: Point3<f64>,
        /// How far behind the surface the solid extends (metres, ≥ 0).
        thickness: f64,
    },
    /// Each surface voxel's column down to the voxel holding the plane
    /// `z = table_z` (metres). Voxels below the table are left alone.
    Support {
        /// Height of the supporting plane (metres).
        table_z: f64,
    },
    /// [`Fill::Occlusion`]'s voxels, each with its column down to the plane
    /// `z = table_z`, as [`Fill::Support`] fills it.
    Tabletop {
        /// Camera origin in world coordinates (metres).
        camera: Point3<f64>,
        /// How far behind the surface the solid extends (metres, ≥ 0).
        thickness: f64,
        /// Height of the supporting plane (metres).
        table_z: f64,
    },
}

impl Fill {
    /// The thickness behind the surface that `jpp sdf` and
    /// `jpp.Sdf.from_cloud` use when none is given (metres).
    pub const DEFAULT_THICKNESS: f64 = 0.03;

    /// Whether the fill looks along camera rays: it uses a camera and a
    /// thickness (`occlusion`, `tabletop`).
    pub fn uses_camera(&self) -> bool {
        matches!(self, Fill::Occlusion { .. } | Fill::Tabletop { .. })
    }

    /// Whether the fill goes down to a table plane (`support`, `tabletop`).
    pub fn uses_table(&self) -> bool {
        matches!(self, Fill::Support { .. } | Fill::Tabletop { .. })
    }

    /// The name used on the command line and in files: `none`, `occlusion`,
    /// `support`, `tabletop`.
    pub fn name(&self) -> &'static str {
        match self {
            Fill::Surface => "none",
            Fill::Occlusion { .. } => "occlusion",
            Fill::Support { .. } => "support",
            Fill::Tabletop { .. } => "tabletop",
        }
    }

    /// Checks that the parameters are finite and in range.
    pub fn validate(&self) -> Result<()> {
        match *self {
            Fill::Surface => Ok(()),
            Fill::Occlusion { camera, thickness } => check_ray(self.name(), camera, thickness),
            Fill::Support { table_z } => check_table(self.name(), table_z),
            Fill::Tabletop { camera, thickness, table_z } => {
                check_ray(self.name(), camera, thickness)?;
                check_table(self.name(), table_z)
            }
        }
    }

    /// Appends to `out` the linear indices of the voxels that surface voxel
    /// `v` occupies under this fill: `v` itself first, each voxel once.
    pub(crate) fn voxels_of(&self, grid: &Grid, v: [usize; 3], out: &mut Vec<u32>) {
        out.push(grid.index(v) as u32);
        match *self {
            Fill::Surface => {}
            Fill::Occlusion { camera, thickness } => occlusion_ray(grid, v, camera, thickness, out),
            Fill::Support { table_z } => column_below(grid, v, table_z, out),
            Fill::Tabletop { camera, thickness, table_z } => {
                let start = out.len();
                occlusion_ray(grid, v, camera, thickness, out);
                // Under each column the ray crosses, from below its lowest
                // voxel on the ray. The ray steps one way only along each
                // axis, so a column's ray voxels come one after another and
                // the lowest is the first or the last of them; filling once
                // per such run, every voxel comes once.
                let end = out.len();
                let mut first = start - 1;
                for n in start - 1..end {
                    let c = grid.coords(out[n] as usize);
                    let run_ends = n + 1 == end || grid.coords(out[n + 1] as usize)[..2] != c[..2];
                    if run_ends {
                        let lowest = grid.coords(out[first] as usize)[2].min(c[2]);
                        column_below(grid, [c[0], c[1], lowest], table_z, out);
                        first = n + 1;
                    }
                }
            }
        }
    }
}

fn check_ray(fill: &'static str, camera: Point3<f64>, thickness: f64) -> Result<()> {
    if let Some(value) = camera.iter().copied().find(|v| !v.is_finite()) {
        return Err(Error::InvalidFill { fill, parameter: "camera", value });
    }
    if !(thickness.is_finite() && thickness >= 0.0) {
        return Err(Error::InvalidFill { fill, parameter: "thickness", value: thickness });
    }
    Ok(())
}

fn check_table(fill: &'static str, table_z: f64) -> Result<()> {
    if !table_z.is_finite() {
        return Err(Error::InvalidFill { fill, parameter: "table_z", value: table_z });
    }
    Ok(())
}

/// The voxels of `v`'s column below it, down to the one holding the plane
/// `z = table_z` (none where the table is above `v`), top first.
fn column_below(grid: &Grid, v: [usize; 3], table_z: f64, out: &mut Vec<u32>) {
    let k_table = ((table_z - grid.min().z) / grid.voxel_size()).floor();
    // Clamp below the grid to 0; a table above `v` fills nothing.
    let k_table = if k_table < 0.0 { 0 } else { k_table.min(usize::MAX as f64) as usize };
    for k in (k_table..v[2]).rev() {
        out.push(grid.index([v[0], v[1], k]) as u32);
    }
}

/// Voxels crossed by the segment from the centre of `v` to `thickness` metres
/// further along the ray from `camera`, excluding `v` (Amanatides & Woo's
/// traversal, "A Fast Voxel Traversal Algorithm for Ray Tracing", 1987).
fn occlusion_ray(grid: &Grid, v: [usize; 3], camera: Point3<f64>, thickness: f64, out: &mut Vec<u32>) {
    let h = grid.voxel_size();
    let dims = grid.dims();
    let dir = grid.voxel_center(v) - camera;
    let len = dir.norm();
    if len < 1e-12 * h || thickness == 0.0 {
        return;
    }
    let dir = dir / len;
    let mut cell = v.map(|x| x as i64);
    let mut step = [0i64; 3];
    let mut t_max = [f64::INFINITY; 3];
    let mut t_delta = [f64::INFINITY; 3];
    for a in 0..3 {
        if dir[a] != 0.0 {
            step[a] = if dir[a] > 0.0 { 1 } else { -1 };
            // From the centre, the next face is half a voxel away.
            t_max[a] = 0.5 * h / dir[a].abs();
            t_delta[a] = h / dir[a].abs();
        }
    }
    loop {
        let a = if t_max[0] <= t_max[1] && t_max[0] <= t_max[2] {
            0
        } else if t_max[1] <= t_max[2] {
            1
        } else {
            2
        };
        if t_max[a] > thickness {
            return;
        }
        cell[a] += step[a];
        if cell[a] < 0 || cell[a] >= dims[a] as i64 {
            return;
        }
        t_max[a] += t_delta[a];
        out.push(grid.index(cell.map(|x| x as usize)) as u32);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> Grid {
        Grid::new(Point3::new(0.0, 0.0, 0.0), 0.01, [10, 10, 10]).unwrap()
    }

    #[test]
    fn support_fills_the_column_down_to_the_table() {
        let g = grid();
        let mut out = vec![];
        Fill::Support { table_z: 0.021 }.voxels_of(&g, [3, 4, 7], &mut out);
        let ks: Vec<usize> = out.iter().map(|&i| g.coords(i as usize)[2]).collect();
        assert_eq!(ks, vec![7, 6, 5, 4, 3, 2]);
        out.clear();
        Fill::Support { table_z: 0.09 }.voxels_of(&g, [3, 4, 7], &mut out);
        assert_eq!(out.len(), 1, "a point below the table fills only its voxel");
        out.clear();
        Fill::Support { table_z: -5.0 }.voxels_of(&g, [3, 4, 2], &mut out);
        assert_eq!(out.len(), 3, "a table below the grid fills down to k = 0");
    }

    #[test]
    fn occlusion_along_an_axis_fills_thickness_voxels() {
        let g = grid();
        let mut out = vec![];
        let fill = Fill::Occlusion { camera: Point3::new(0.055, 0.055, 1.0), thickness: 0.03 };
        fill.voxels_of(&g, [5, 5, 8], &mut out);
        let got: Vec<[usize; 3]> = out.iter().map(|&i| g.coords(i as usize)).collect();
        assert_eq!(got, vec![[5, 5, 8], [5, 5, 7], [5, 5, 6], [5, 5, 5]]);
    }

    #[test]
    fn tabletop_fills_under_the_occlusion_ray_once_per_voxel() {
        let g = grid();
        let (thickness, table_z) = (0.04, 0.021);
        // Seen from above the ray slants down, from below it climbs: a
        // column's lowest ray voxel is then the last of its run, or the first.
        for (camera, v) in [(Point3::new(-1.0, 0.055, 1.0), [5, 5, 8]), (Point3::new(-1.0, 0.055, -1.0), [5, 5, 8])] {
            let mut out = vec![];
            Fill::Tabletop { camera, thickness, table_z }.voxels_of(&g, v, &mut out);
            let mut ray = vec![];
            Fill::Occlusion { camera, thickness }.voxels_of(&g, v, &mut ray);
            assert_eq!(out[0], ray[0], "the surface voxel comes first");
            let mut unique = out.clone();
            unique.sort_unstable();
            unique.dedup();
            assert_eq!(unique.len(), out.len(), "every voxel once (camera {camera:?})");
            // Independently: a voxel is filled iff it is on the ray, or below
            // a ray voxel of its column and not below the table's voxel (k = 2).
            let rays: Vec<[usize; 3]> = ray.iter().map(|&i| g.coords(i as usize)).collect();
            for i in 0..g.len() {
                let c = g.coords(i);
                let expected = rays.contains(&c) || (c[2] >= 2 && rays.iter().any(|r| r[..2] == c[..2] && r[2] > c[2]));
                assert_eq!(unique.binary_search(&(i as u32)).is_ok(), expected, "voxel {c:?} (camera {camera:?})");
            }
            assert!(out.len() > 2 * ray.len(), "the ray slants, so its columns add voxels");
        }
    }

    #[test]
    fn invalid_parameters_are_rejected() {
        let bad = Fill::Occlusion { camera: Point3::new(f64::NAN, 0.0, 0.0), thickness: 0.1 };
        assert!(matches!(bad.validate(), Err(Error::InvalidFill { parameter: "camera", .. })));
        let bad = Fill::Occlusion { camera: Point3::origin(), thickness: -1.0 };
        assert!(matches!(bad.validate(), Err(Error::InvalidFill { parameter: "thickness", .. })));
        assert!(Fill::Support { table_z: f64::INFINITY }.validate().is_err());
        let tabletop = |thickness, table_z| Fill::Tabletop { camera: Point3::origin(), thickness, table_z };
        assert!(tabletop(0.03, 0.0).validate().is_ok());
        let bad = tabletop(0.03, f64::NAN);
        assert!(matches!(bad.validate(), Err(Error::InvalidFill { fill: "tabletop", parameter: "table_z", .. })));
        let bad = tabletop(-0.1, 0.0);
        assert!(matches!(bad.validate(), Err(Error::InvalidFill { fill: "tabletop", parameter: "thickness", .. })));
    }
}
