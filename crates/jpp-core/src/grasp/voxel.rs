//! The object-centred frame and occupancy grid.
//!
//! Frame O: origin at the centroid of the object's cloud, z along the world
//! z (up), x along the principal axis of the cloud's horizontal spread,
//! signed so that it points along world +x (or +y if perpendicular to x).
//! Grid: a cube of [`GRID_SIDE`] = 0.32 m centred on O's origin, [`VOXELS`]
//! = 32 cells a side (1 cm), which holds every YCB-like object (the
//! tallest, 0.25 m, is centred by its centroid). Cell (i, j, k) covers
//! `O + (−0.16 + (i, j, k)·0.01) … +0.01` along O's x, y, z; the array is
//! C order with i slowest, the layout of a `[1, 1, 32, 32, 32]` tensor
//! whose depth, height, width are O's x, y, z.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::{Error, Result};

/// Cells along each side of the grid.
pub const VOXELS: usize = 32;
/// Side of the grid's cube (metres).
pub const GRID_SIDE: f64 = 0.32;

/// The object-centred frame of a cloud.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObjectFrame {
    /// `X_WO`: the frame in the world.
    pub pose: Isometry3<f64>,
    /// Size of the cloud's bounding box along O's axes (metres).
    pub extent: Vector3<f64>,
}

/// Fewest finite points a cloud needs to define a frame.
pub const MIN_POINTS: usize = 10;

impl ObjectFrame {
    /// The frame of a cloud (world frame). Non-finite points are ignored;
    /// fewer than [`MIN_POINTS`] finite ones is an error.
    pub fn from_cloud(points: &[Point3<f64>]) -> Result<Self> {
        let pts: Vec<&Point3<f64>> = points.iter().filter(|p| p.coords.iter().all(|c| c.is_finite())).collect();
        if pts.len() < MIN_POINTS {
            return Err(Error::InvalidInput(format!(
                "object cloud has {} finite points; at least {MIN_POINTS} are needed",
                pts.len()
            )));
        }
        let n = pts.len() as f64;
        let c = pts.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / n;
        let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
        for p in &pts {
            let d = p.coords - c;
            sxx += d.x * d.x;
            syy += d.y * d.y;
            sxy += d.x * d.y;
        }
        // Principal axis of the 2 × 2 covariance: angle ½·atan2(2 s_xy, s_xx − s_yy).
        let mut yaw = 0.5 * (2.0 * sxy).atan2(sxx - syy);
        let (cx, cy) = (yaw.cos(), yaw.sin());
        if cx < -1e-9 || (cx.abs() <= 1e-9 && cy < 0.0) {
            yaw += std::f64::consts::PI;
        }
        let pose =
            Isometry3::from_parts(Translation3::from(c), UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw));
        let inv = pose.inverse();
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for p in &pts {
            let q = (inv * *p).coords;
            lo = lo.inf(&q);
            hi = hi.sup(&q);
        }
        Ok(Self { pose, extent: hi - lo })
    }
}

/// An occupancy grid in an object frame.
#[derive(Clone, Debug, PartialEq)]
pub struct VoxelGrid {
    /// The frame.
    pub frame: ObjectFrame,
    /// 1.0 where a point fell, else 0.0; `VOXELS³` cells, C order.
    pub occupancy: Vec<f32>,
    /// Points that fell in the grid.
    pub inside: usize,
    /// Finite points outside it.
    pub outside: usize,
}

impl VoxelGrid {
    /// Index of the cell holding `p_O` (a point in O), if inside.
    pub fn cell(p: &Point3<f64>) -> Option<usize> {
        let h = GRID_SIDE / VOXELS as f64;
        let mut idx = 0;
        for k in 0..3 {
            let f = ((p[k] + GRID_SIDE / 2.0) / h).floor();
            if !(0.0..VOXELS as f64).contains(&f) {
                return None;
            }
            idx = idx * VOXELS + f as usize;
        }
        Some(idx)
    }

    /// Occupied cells.
    pub fn occupied(&self) -> usize {
        self.occupancy.iter().filter(|&&v| v > 0.0).count()
    }
}

/// The occupancy grid of a cloud (world frame) in its own object frame.
pub fn voxelize(points: &[Point3<f64>]) -> Result<VoxelGrid> {
    let frame = ObjectFrame::from_cloud(points)?;
    Ok(voxelize_in(points, &frame))
}

/// The occupancy grid of a cloud in a given frame.
pub fn voxelize_in(points: &[Point3<f64>], frame: &ObjectFrame) -> VoxelGrid {
    let inv = frame.pose.inverse();
    let mut occupancy = vec![0.0f32; VOXELS * VOXELS * VOXELS];
    let (mut inside, mut outside) = (0, 0);
    for p in points.iter().filter(|p| p.coords.iter().all(|c| c.is_finite())) {
        match VoxelGrid::cell(&(inv * p)) {
            Some(i) => {
                occupancy[i] = 1.0;
                inside += 1;
            }
            None => outside += 1,
        }
    }
    VoxelGrid { frame: *frame, occupancy, inside, outside }
}
