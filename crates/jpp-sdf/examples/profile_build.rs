//! Builds the benchmark scene's field repeatedly, for profilers.
//! `cargo run --release -p jpp-sdf --example profile_build`
#![allow(clippy::unwrap_used)]
use jpp_sdf::{Fill, Grid, Sdf, synthetic};

fn main() {
    let scene = synthetic::tabletop(42, 6, 640, 480);
    let grid = Grid::from_bounds(scene.min, scene.max, 0.005).unwrap();
    let t = std::time::Instant::now();
    let n = 40;
    for _ in 0..n {
        let fill = if std::env::args().any(|a| a == "occlusion") {
            Fill::Occlusion { camera: scene.camera, thickness: 0.03 }
        } else {
            Fill::Surface
        };
        std::hint::black_box(Sdf::from_points(grid.clone(), 0.1, &scene.points, &fill).unwrap());
    }
    println!("{:.2} ms per build", t.elapsed().as_secs_f64() * 1e3 / n as f64);
}
