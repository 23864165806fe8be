#!/usr/bin/env bash
# The main job: plan a pick and place of the bundled scene end to end (jpp
# demo: the clouds in assets/scenes/pick_place/ → SDFs, grasp networks,
# priors, joint solve, motion → out/demo/plan.{json,png}), then execute the
# plan in jpp-sim's physics and judge it as the paper does. Before that, the
# parts on their own: the exact SDF of a tabletop cloud, and jpp-sim
# rendering the scene.
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p out
# The workspace's binaries (jpp, jpp-sim) and examples, built together and
# not with `cargo run -p`: cargo resolves features over what it is asked to
# build, and this selection is the one `cargo test` builds, so CI compiles
# every dependency once (docs/ci.md).
cargo build --locked --quiet --bins --examples
bin="${CARGO_TARGET_DIR:-target}/debug"
"$bin/jpp" demo --out out/demo
"$bin/jpp-sim" execute \
    --scene assets/scenes/pick_place/scene.json --jpp-plan out/demo/plan.json \
    > out/demo/outcome.json
# One line per outcome; where Python cannot read it, says why (the last
# line of Python's error) and shows the outcome's success line instead.
# Returns 0 when the outcome is a success, 1 when it is not: the demo goes
# on to its other parts and exits with status 1 at the end if either plan
# failed in physics (jpp-sim's `execute` itself exits 0 with any outcome:
# a failed execution is data, not an error of the command).
summary() {
local status=0
python3 - "$1" "$2" 2> out/summary.err <<'PY' || status=$?
import json, sys
o = json.load(open(sys.argv[2]))
p = o["place"] or {}
print(f"{sys.argv[1]} in jpp-sim: success={o['success']} grasp={o['grasp']['success']} "
      f"place={p.get('success')} error={p.get('position_error', float('nan')):.3f} m "
      f"arm collisions={len(o['arm']['collisions'])}")
sys.exit(0 if o["success"] is True else 3)
PY
case "$status" in
    0) return 0 ;;
    3) return 1 ;;
esac
echo "$1: could not summarise $2 ($(tail -n 1 out/summary.err)); its success line:" >&2
local line
line=$(grep -m1 '"success"' "$2") || true
echo "$line" >&2
[[ "$line" == *true* ]]
}
failed=()
summary "jpp demo plan executed" out/demo/outcome.json || failed+=("the jpp demo plan (out/demo/outcome.json)")
# The exact signed distance field of the bundled tabletop scene (a
# partial-view depth cloud, see assets/scenes/tabletop/scene.json for its
# camera and workspace), with an occlusion fill: out/tabletop_sdf.{npy,json}
# and a PNG slice.
"$bin/jpp" sdf \
    --cloud assets/scenes/tabletop/cloud.ply \
    --voxel-size 0.005 --min 0,-0.3,-0.05 --max 0.8,0.3,0.35 \
    --fill occlusion --camera -0.2,0.05,0.8 --thickness 0.03 --truncation 0.1 \
    --out out/tabletop_sdf.npy --png out/tabletop_slice.png --slice-z 0.02
# jpp-sim alone: render the bundled pick-and-place scene's depth views and
# clouds (out/pick_place/{pick,place}/), and execute its hand-made plan.
"$bin/jpp-sim" render \
    --scene assets/scenes/pick_place/scene.json --out out/pick_place > out/pick_place_render.json
"$bin/jpp-sim" execute \
    --scene assets/scenes/pick_place/scene.json --plan assets/scenes/pick_place/plan.json \
    > out/pick_place_outcome.json
summary "hand-made plan" out/pick_place_outcome.json || failed+=("the hand-made plan (out/pick_place_outcome.json)")
if [ "${#failed[@]}" -gt 0 ]; then
    for f in "${failed[@]}"; do echo "demo: $f failed in physics" >&2; done
    exit 1
fi
