//! SDF benchmarks (DESIGN.md §4 targets), each beside a naive baseline
//! measured in the same run. Figures go to docs/benchmarks.md.
//!
//! Run: `cargo bench -p jpp-sdf --bench sdf`
#![allow(clippy::unwrap_used)]

use std::collections::VecDeque;
use std::hint::black_box;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use jpp_sdf::{Fill, Gradient, Grid, Sample, Sdf, synthetic};
use nalgebra::{Point3, Vector3};

const VOXEL: f64 = 0.005;
const TRUNCATION: f64 = 0.1;

fn scene() -> (synthetic::TabletopCloud, Grid) {
    let scene = synthetic::tabletop(42, 6, 640, 480);
    let grid = Grid::from_bounds(scene.min, scene.max, VOXEL).unwrap();
    assert_eq!(grid.dims(), [160, 120, 80]);
    (scene, grid)
}

/// ~5 k points on the surface of a 6 × 9 × 17.5 cm box (a sugar box) standing at (x, y).
fn object(x: f64, y: f64) -> Vec<Point3<f64>> {
    let half = Vector3::new(0.030, 0.0445, 0.0875);
    let mut pts = Vec::new();
    let n = 24; // points per edge unit; ~5 k in all
    for face in 0..6 {
        let (a, s) = (face / 2, if face % 2 == 0 { -1.0 } else { 1.0 });
        let (b, c) = ((a + 1) % 3, (a + 2) % 3);
        let (nb, nc) = ((half[b] / half.max() * n as f64) as usize * 2, (half[c] / half.max() * n as f64) as usize * 2);
        for i in 0..nb {
            for j in 0..nc {
                let mut p = Vector3::zeros();
                p[a] = s * half[a];
                p[b] = -half[b] + 2.0 * half[b] * (i as f64 + 0.5) / nb as f64;
                p[c] = -half[c] + 2.0 * half[c] * (j as f64 + 0.5) / nc as f64;
                pts.push(Point3::new(x, y, half.z) + p);
            }
        }
    }
    pts
}

/// The paper's approach on a CPU: a 26-neighbour brushfire from the
/// occupied set outwards and from the free set inwards, one layer per pass
/// (chessboard distance), to the truncation.
fn brushfire(grid: &Grid, occ: &[bool], truncation: f64) -> Vec<f32> {
    let [nx, ny, nz] = grid.dims();
    let layers = (truncation / grid.voxel_size()).ceil() as u32;
    let mut layer = vec![u32::MAX; occ.len()];
    let mut queue = VecDeque::new();
    // Seeds: voxels on the boundary between occupied and free, per side.
    for (i, &o) in occ.iter().enumerate() {
        let [x, y, z] = grid.coords(i);
        let mut boundary = false;
        for_neighbours(x, y, z, [nx, ny, nz], |j| boundary |= occ[j] != o);
        if boundary {
            layer[i] = 1;
            queue.push_back(i);
        }
    }
    while let Some(i) = queue.pop_front() {
        if layer[i] >= layers {
            continue;
        }
        let [x, y, z] = grid.coords(i);
        let next = layer[i] + 1;
        for_neighbours(x, y, z, [nx, ny, nz], |j| {
            if occ[j] == occ[i] && layer[j] == u32::MAX {
                layer[j] = next;
                queue.push_back(j);
            }
        });
    }
    let h = grid.voxel_size() as f32;
    layer
        .iter()
        .zip(occ)
        .map(|(&l, &o)| {
            let d = if l == u32::MAX { truncation as f32 } else { (l as f32 * h).min(truncation as f32) };
            if o { -d } else { d }
        })
        .collect()
}

fn for_neighbours(x: usize, y: usize, z: usize, dims: [usize; 3], mut f: impl FnMut(usize)) {
    for dx in -1i64..=1 {
        for dy in -1i64..=1 {
            for dz in -1i64..=1 {
                let (a, b, c) = (x as i64 + dx, y as i64 + dy, z as i64 + dz);
                if (dx, dy, dz) != (0, 0, 0)
                    && (0..dims[0] as i64).contains(&a)
                    && (0..dims[1] as i64).contains(&b)
                    && (0..dims[2] as i64).contains(&c)
                {
                    f(((a as usize) * dims[1] + b as usize) * dims[2] + c as usize);
                }
            }
        }
    }
}

fn build(c: &mut Criterion) {
    let (scene, grid) = scene();
    eprintln!("cloud: {} points, grid {:?} = {} voxels", scene.points.len(), grid.dims(), grid.len());
    let occlusion = Fill::Occlusion { camera: scene.camera, thickness: 0.03 };
    let mut g = c.benchmark_group("build_160x120x80");
    g.sample_size(20);
    g.bench_function("jpp_surface", |b| {
        b.iter(|| Sdf::from_points(grid.clone(), TRUNCATION, black_box(&scene.points), &Fill::Surface).unwrap())
    });
    g.bench_function("jpp_occlusion", |b| {
        b.iter(|| Sdf::from_points(grid.clone(), TRUNCATION, black_box(&scene.points), &occlusion).unwrap())
    });
    let tabletop = Fill::Tabletop { camera: scene.camera, thickness: 0.03, table_z: scene.table_z };
    g.bench_function("jpp_tabletop", |b| {
        b.iter(|| Sdf::from_points(grid.clone(), TRUNCATION, black_box(&scene.points), &tabletop).unwrap())
    });
    let (sdf, _) = Sdf::from_points(grid.clone(), TRUNCATION, &scene.points, &Fill::Surface).unwrap();
    let occ: Vec<bool> = (0..grid.len()).map(|i| sdf.is_occupied(grid.coords(i))).collect();
    g.sample_size(10);
    g.bench_function("baseline_brushfire26_surface", |b| b.iter(|| brushfire(&grid, black_box(&occ), TRUNCATION)));
    g.finish();
}

fn incremental(c: &mut Criterion) {
    let (scene, grid) = scene();
    let obj = object(0.72, 0.24);
    eprintln!("object: {} points", obj.len());
    let mut g = c.benchmark_group("incremental_add_object");
    g.sample_size(20);
    for truncation in [0.03, 0.05, TRUNCATION] {
        let fill = Fill::Occlusion { camera: scene.camera, thickness: 0.03 };
        let (sdf, _) = Sdf::from_points(grid.clone(), truncation, &scene.points, &fill).unwrap();
        g.bench_function(format!("jpp_add_T{truncation}"), |b| {
            b.iter_batched_ref(
                || sdf.clone(),
                |s| s.add_points(black_box(&obj), &Fill::Surface).unwrap(),
                BatchSize::LargeInput,
            )
        });
        g.bench_function(format!("jpp_remove_T{truncation}"), |b| {
            let mut with = sdf.clone();
            with.add_points(&obj, &Fill::Surface).unwrap();
            b.iter_batched_ref(
                || with.clone(),
                |s| s.remove_points(black_box(&obj), &Fill::Surface).unwrap(),
                BatchSize::LargeInput,
            )
        });
    }
    // As the planner adds a placed object (`SceneModel::add_placed`): its
    // points filled down to the table.
    let fill = Fill::Occlusion { camera: scene.camera, thickness: 0.03 };
    let (sdf, _) = Sdf::from_points(grid.clone(), TRUNCATION, &scene.points, &fill).unwrap();
    let support = Fill::Support { table_z: scene.table_z };
    g.bench_function(format!("jpp_add_support_T{TRUNCATION}"), |b| {
        b.iter_batched_ref(|| sdf.clone(), |s| s.add_points(black_box(&obj), &support).unwrap(), BatchSize::LargeInput)
    });
    // Baseline: rebuild everything with the object in it.
    g.bench_function(format!("baseline_full_rebuild_T{TRUNCATION}"), |b| {
        b.iter(|| {
            let (mut s, _) = Sdf::from_points(grid.clone(), TRUNCATION, &scene.points, &fill).unwrap();
            s.add_points(&obj, &Fill::Surface).unwrap();
            s
        })
    });
    g.finish();
}

fn queries(c: &mut Criterion) {
    let (scene, grid) = scene();
    let fill = Fill::Occlusion { camera: scene.camera, thickness: 0.03 };
    let (sdf, _) = Sdf::from_points(grid.clone(), TRUNCATION, &scene.points, &fill).unwrap();
    let field = sdf.field();
    // 1 M points uniform over the grid box (cache-hostile), and 1 M clustered
    // within 10 cm of a spot (as a placed object's and hand's points are).
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut rnd = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let (min, max) = (grid.min(), grid.max());
    let uniform: Vec<Point3<f64>> = (0..1_000_000)
        .map(|_| {
            Point3::new(
                min.x + rnd() * (max.x - min.x),
                min.y + rnd() * (max.y - min.y),
                min.z + rnd() * (max.z - min.z),
            )
        })
        .collect();
    let clustered: Vec<Point3<f64>> =
        (0..1_000_000).map(|_| Point3::new(0.3 + 0.1 * rnd(), -0.05 + 0.1 * rnd(), 0.02 + 0.1 * rnd())).collect();
    let mut out = vec![Sample::NAN; uniform.len()];
    let mut g = c.benchmark_group("query_1M_with_gradient");
    g.sample_size(20);
    g.bench_function("jpp_uniform", |b| b.iter(|| field.sample_batch(black_box(&uniform), &mut out).unwrap()));
    g.bench_function("jpp_clustered", |b| b.iter(|| field.sample_batch(black_box(&clustered), &mut out).unwrap()));
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    g.bench_function("jpp_uniform_1thread", |b| {
        b.iter(|| one.install(|| field.sample_batch(black_box(&uniform), &mut out).unwrap()))
    });
    // The slope of the interpolated distance (double precision) instead of
    // the blended stored gradients.
    g.bench_function("jpp_uniform_slope", |b| {
        b.iter(|| field.sample_batch_with(black_box(&uniform), &mut out, Gradient::Slope).unwrap())
    });
    // Baseline: gradient by central differences of interpolated distances
    // (7 interpolations per point), what one does without stored gradients.
    g.bench_function("baseline_fd_gradient_uniform", |b| {
        b.iter(|| {
            use rayon::prelude::*;
            let e = 0.5 * VOXEL;
            out.par_iter_mut().zip(black_box(&uniform)).for_each(|(o, p)| {
                let d = |q: Point3<f64>| field.sample(&q).distance;
                let grad = Vector3::new(
                    d(p + Vector3::x() * e) - d(p - Vector3::x() * e),
                    d(p + Vector3::y() * e) - d(p - Vector3::y() * e),
                    d(p + Vector3::z() * e) - d(p - Vector3::z() * e),
                ) / (2.0 * e);
                *o = Sample { distance: d(*p), gradient: grad };
            })
        })
    });
    g.finish();
}

criterion_group!(benches, build, incremental, queries);
criterion_main!(benches);
