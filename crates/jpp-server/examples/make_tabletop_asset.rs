//! Regenerates the bundled scene `assets/scenes/tabletop/`: a synthetic
//! partial-view cloud of a table with six objects (jpp_sdf::synthetic) and
//! the camera and workspace it was made with.
//!
//! `cargo run -p jpp-server --example make_tabletop_asset`

use std::path::Path;

use anyhow::Result;

fn main() -> Result<()> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/scenes/tabletop");
    std::fs::create_dir_all(&dir)?;
    let scene = jpp_sdf::synthetic::tabletop(2026, 6, 320, 240);
    jpp_server::cloud_io::write_ply(&dir.join("cloud.ply"), &scene.points)?;
    let meta = serde_json::json!({
        "description": "Synthetic partial-view depth cloud: a 0.8 x 0.6 m table top at z = 0 with six YCB-sized boxes and cylinders, one 320x240 pinhole camera (44 deg horizontal field of view), 1 mm depth noise, 2 % dropout. Made by crates/jpp-server/examples/make_tabletop_asset.rs (seed 2026).",
        "cloud": "cloud.ply",
        "points": scene.points.len(),
        "camera": [scene.camera.x, scene.camera.y, scene.camera.z],
        "table_z": scene.table_z,
        "min": [scene.min.x, scene.min.y, scene.min.z],
        "max": [scene.max.x, scene.max.y, scene.max.z],
    });
    std::fs::write(dir.join("scene.json"), serde_json::to_string_pretty(&meta)? + "\n")?;
    println!("wrote {} points to {}", scene.points.len(), dir.join("cloud.ply").display());
    Ok(())
}
