//! `jpp sdf`: build a signed distance field from a cloud file and save it.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use jpp_sdf::{Fill, Grid, Sdf};
use nalgebra::Point3;
use serde::Serialize;

use crate::cloud_io;
use crate::slice_png;

/// Fill mode on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum FillArg {
    /// Only voxels holding points.
    None,
    /// Voxels behind each surface, seen from --camera, up to --thickness.
    Occlusion,
    /// Each surface voxel's column down to --table-z.
    Support,
    /// Both: behind each surface as for occlusion, and down to --table-z
    /// under that (objects standing on a table, seen from --camera).
    Tabletop,
}

/// Arguments of `jpp sdf`.
#[derive(Debug, Clone, Args)]
pub struct SdfArgs {
    /// Point cloud: .ply (ascii or binary, float or double x y z) or .npy (N×3 float32/float64).
    #[arg(long)]
    pub cloud: PathBuf,
    /// Voxel edge length (metres).
    #[arg(long)]
    pub voxel_size: f64,
    /// Minimum corner of the grid, X,Y,Z (metres).
    #[arg(long, value_parser = parse_xyz, allow_hyphen_values = true)]
    pub min: [f64; 3],
    /// Maximum corner of the grid, X,Y,Z (metres).
    #[arg(long, value_parser = parse_xyz, allow_hyphen_values = true)]
    pub max: [f64; 3],
    /// How observed points become occupied voxels.
    #[arg(long, value_enum, default_value_t = FillArg::None)]
    pub fill: FillArg,
    /// Camera origin X,Y,Z (metres); required by --fill occlusion and tabletop.
    #[arg(long, value_parser = parse_xyz, allow_hyphen_values = true)]
    pub camera: Option<[f64; 3]>,
    /// Depth of solid behind each seen surface for --fill occlusion and
    /// tabletop (metres) [default: 0.03].
    #[arg(long)]
    pub thickness: Option<f64>,
    /// Table plane height (metres); required by --fill support and tabletop
    /// (also the default height of --png's slice).
    #[arg(long, allow_hyphen_values = true)]
    pub table_z: Option<f64>,
    /// Distances are clamped to ± this (metres).
    #[arg(long, default_value_t = 0.1)]
    pub truncation: f64,
    /// Refuse grids with more voxels than this.
    #[arg(long, default_value_t = 20_000_000)]
    pub max_voxels: u64,
    /// Output: float32 array (nx, ny, nz), C order (.npy); its sidecar is
    /// written beside it with the extension .json (`sdf.npy` → `sdf.json`).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write a horizontal slice as a PNG.
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Height of the PNG slice (metres); default: 2 cm above --table-z, else mid-grid.
    #[arg(long, allow_hyphen_values = true)]
    pub slice_z: Option<f64>,
}

fn parse_xyz(s: &str) -> Result<[f64; 3], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!("expected X,Y,Z, got '{s}'"));
    }
    let mut v = [0.0; 3];
    for (slot, part) in v.iter_mut().zip(&parts) {
        *slot = part.parse::<f64>().map_err(|e| format!("'{part}' in '{s}': {e}"))?;
        if !slot.is_finite() {
            return Err(format!("'{part}' in '{s}' is not finite"));
        }
    }
    Ok(v)
}

/// The sidecar `OUT.json`: everything needed to use the array.
#[derive(Debug, Serialize, serde::Deserialize, PartialEq)]
pub struct SdfMeta {
    /// Minimum grid corner (metres); voxel (i,j,k) has its centre at min + (i+½, j+½, k+½)·voxel_size.
    pub min: [f64; 3],
    /// Voxel edge (metres).
    pub voxel_size: f64,
    /// Voxels along x, y, z: the array's shape.
    pub dims: [usize; 3],
    /// Distances are clamped to ± truncation (metres).
    pub truncation: f64,
    /// Fill mode: none, occlusion, support or tabletop.
    pub fill: String,
    /// Camera origin of an occlusion or tabletop fill.
    pub camera: Option<[f64; 3]>,
    /// Thickness of an occlusion or tabletop fill (metres).
    pub thickness: Option<f64>,
    /// Table height of a support or tabletop fill (metres).
    pub table_z: Option<f64>,
    /// Points in the file.
    pub points: usize,
    /// Points used.
    pub points_used: usize,
    /// Points dropped for NaN or infinite coordinates.
    pub dropped_non_finite: usize,
    /// Finite points dropped for falling outside the grid.
    pub dropped_outside: usize,
    /// Voxels occupied.
    pub occupied_voxels: usize,
    /// Wall time of the build (ms), reading and writing excluded.
    pub build_ms: f64,
}

/// What `run` did, for the caller to report.
#[derive(Debug)]
pub struct SdfReport {
    /// The metadata written beside the array.
    pub meta: SdfMeta,
    /// Path of the sidecar.
    pub meta_path: PathBuf,
}

/// A warning for each flag given that `fill` (the fill of `args`) does not
/// use (the run goes on).
pub fn unused_flags(args: &SdfArgs, fill: &Fill) -> Vec<String> {
    let (camera, table) = (fill.uses_camera(), fill.uses_table());
    let mut out = vec![];
    if !camera && args.camera.is_some() {
        out.push("--camera is used by --fill occlusion and tabletop only; it is ignored here".to_string());
    }
    if !camera && args.thickness.is_some() {
        out.push("--thickness is used by --fill occlusion and tabletop only; it is ignored here".to_string());
    }
    if !table && args.table_z.is_some() {
        let png = if args.png.is_some() && args.slice_z.is_none() { " (it still sets the --png slice)" } else { "" };
        out.push(format!("--table-z is used by --fill support and tabletop only; the fill ignores it{png}"));
    }
    out
}

/// The fill `--fill` asks for, with the flags it needs.
pub fn fill_of(args: &SdfArgs) -> Result<Fill> {
    let thickness = args.thickness.unwrap_or(Fill::DEFAULT_THICKNESS);
    let fill = match args.fill {
        FillArg::None => Fill::Surface,
        FillArg::Occlusion => {
            let Some(c) = args.camera else { bail!("--fill occlusion needs --camera X,Y,Z") };
            Fill::Occlusion { camera: Point3::from(c), thickness }
        }
        FillArg::Support => {
            let Some(table_z) = args.table_z else { bail!("--fill support needs --table-z Z") };
            Fill::Support { table_z }
        }
        FillArg::Tabletop => {
            let Some(c) = args.camera else { bail!("--fill tabletop needs --camera X,Y,Z") };
            let Some(table_z) = args.table_z else { bail!("--fill tabletop needs --table-z Z") };
            Fill::Tabletop { camera: Point3::from(c), thickness, table_z }
        }
    };
    fill.validate()?;
    Ok(fill)
}

/// Runs `jpp sdf`.
pub fn run(args: &SdfArgs) -> Result<SdfReport> {
    let fill = fill_of(args)?;
    for w in unused_flags(args, &fill) {
        eprintln!("warning: {w}");
    }
    let grid = Grid::from_bounds(Point3::from(args.min), Point3::from(args.max), args.voxel_size)?;
    if grid.len() as u64 > args.max_voxels {
        bail!(
            "grid {:?} has {} voxels, over the budget of {} (raise --max-voxels or coarsen --voxel-size)",
            grid.dims(),
            grid.len(),
            args.max_voxels
        );
    }
    if args.out.extension().is_some_and(|e| e.eq_ignore_ascii_case("json")) {
        bail!(
            "--out {}: the array's sidecar takes the name with .json; give the array another (e.g. .npy)",
            args.out.display()
        );
    }
    let points = cloud_io::read_cloud(&args.cloud)?;
    if points.is_empty() {
        bail!("{}: the cloud has no points", args.cloud.display());
    }
    if !points.iter().any(|p| p.iter().all(|v| v.is_finite())) {
        bail!("{}: all {} points have NaN or infinite coordinates", args.cloud.display(), points.len());
    }
    let start = Instant::now();
    let (sdf, update) = Sdf::from_points(grid.clone(), args.truncation, &points, &fill)?;
    let build_ms = start.elapsed().as_secs_f64() * 1e3;
    if update.points.used == 0 {
        eprintln!(
            "warning: none of the {} finite points falls inside the grid; the field is free space",
            points.len() - update.points.non_finite
        );
    }

    let dims = grid.dims();
    // All three outputs, or none (crate::staged).
    let mut files = crate::staged::Staged::default();
    cloud_io::write_npy_f32(&files.path(&args.out)?, &dims.map(|d| d as u64), sdf.distances())
        .with_context(|| format!("writing {}", args.out.display()))?;
    let (camera, thickness, table_z) = match fill {
        Fill::Occlusion { camera, thickness } => (Some(camera.into()), Some(thickness), None),
        Fill::Support { table_z } => (None, None, Some(table_z)),
        Fill::Tabletop { camera, thickness, table_z } => (Some(camera.into()), Some(thickness), Some(table_z)),
        _ => (None, None, None),
    };
    let meta = SdfMeta {
        min: grid.min().into(),
        voxel_size: grid.voxel_size(),
        dims,
        truncation: args.truncation,
        fill: fill.name().to_string(),
        camera,
        thickness,
        table_z,
        points: points.len(),
        points_used: update.points.used,
        dropped_non_finite: update.points.non_finite,
        dropped_outside: update.points.outside,
        occupied_voxels: sdf.occupied_voxels(),
        build_ms,
    };
    let meta_path = args.out.with_extension("json");
    let json = serde_json::to_string_pretty(&meta)?;
    std::fs::write(files.path(&meta_path)?, json + "\n")
        .with_context(|| format!("cannot write {}", meta_path.display()))?;
    if let Some(png) = &args.png {
        let z = args.slice_z.unwrap_or_else(|| match args.table_z {
            Some(t) => t + 0.02,
            None => 0.5 * (grid.min().z + grid.max().z),
        });
        slice_png::write(&files.path(png)?, sdf.field(), z).with_context(|| format!("writing {}", png.display()))?;
    }
    files.commit()?;
    Ok(SdfReport { meta, meta_path })
}

/// The summary line printed by the binary.
pub fn summary(args: &SdfArgs, report: &SdfReport) -> String {
    let m = &report.meta;
    format!(
        "sdf {:?} at {} m ({} fill): {} of {} points used ({} non-finite, {} outside), {} voxels occupied, built in {:.1} ms -> {} (+ {})",
        m.dims,
        m.voxel_size,
        m.fill,
        m.points_used,
        m.points,
        m.dropped_non_finite,
        m.dropped_outside,
        m.occupied_voxels,
        m.build_ms,
        args.out.display(),
        display_name(&report.meta_path),
    )
}

fn display_name(p: &Path) -> String {
    p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
}
