#!/usr/bin/env bash
# The main job: build jpp and compute the exact signed distance field of the
# bundled tabletop scene (a partial-view depth cloud, see
# assets/scenes/tabletop/scene.json for its camera and workspace), with an
# occlusion fill, writing out/tabletop_sdf.{npy,json} and a PNG slice.
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p out
cargo run --locked --quiet -p jpp-server --bin jpp -- sdf \
    --cloud assets/scenes/tabletop/cloud.ply \
    --voxel-size 0.005 --min 0,-0.3,-0.05 --max 0.8,0.3,0.35 \
    --fill occlusion --camera -0.2,0.05,0.8 --thickness 0.03 --truncation 0.1 \
    --out out/tabletop_sdf.npy --png out/tabletop_slice.png --slice-z 0.02
