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
# The physics stand-in for the robot: render the bundled pick-and-place
# scene's depth views and clouds (out/pick_place/{pick,place}/), then
# execute its hand-made plan in rapier and judge it as the paper does.
cargo run --locked --quiet -p jpp-sim --bin jpp-sim -- render \
    --scene assets/scenes/pick_place/scene.json --out out/pick_place > out/pick_place_render.json
cargo run --locked --quiet -p jpp-sim --bin jpp-sim -- execute \
    --scene assets/scenes/pick_place/scene.json --plan assets/scenes/pick_place/plan.json \
    > out/pick_place_outcome.json
python3 - <<'PY' 2>/dev/null || grep -m1 '"success"' out/pick_place_outcome.json
import json
o = json.load(open("out/pick_place_outcome.json"))
p = o["place"] or {}
print(f"pick-and-place in jpp-sim: success={o['success']} grasp={o['grasp']['success']} "
      f"place={p.get('success')} error={p.get('position_error', float('nan')):.3f} m "
      f"arm collisions={len(o['arm']['collisions'])}")
PY
