#!/usr/bin/env bash
# The daemon as a user runs it: `jpp serve` on a loopback port (multicast
# scouting off, as by default), the plan_client example sends the bundled
# scene and asks for a plan, SIGTERM stops the daemon, and its MCAP log is
# read by the official MCAP Python reader (skipped, with a note, when the
# `mcap` and `mcap-protobuf-support` Python packages are missing; .ci/run
# installs them). Writes out/serve/.
set -euo pipefail
cd "$(dirname "$0")/.."
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])' 2>/dev/null || echo 17447)
endpoint="tcp/127.0.0.1:$port"
rm -rf out/serve && mkdir -p out/serve
# All binaries and examples, as in scripts/demo.sh (one build for CI).
cargo build --locked --quiet --bins --examples
target="${CARGO_TARGET_DIR:-target}/debug"
"$target/jpp" serve --listen "$endpoint" --namespace smoke --log-dir out/serve/logs 2> out/serve/serve.log &
pid=$!
trap 'kill -TERM $pid 2>/dev/null || true' EXIT
"$target/examples/plan_client" "$endpoint" smoke
kill -TERM $pid
wait $pid
trap - EXIT
cat out/serve/serve.log
if python3 -c 'import mcap, mcap_protobuf' 2>/dev/null; then
    python3 scripts/check_mcap.py out/serve/logs/*.mcap
else
    echo "(python packages mcap and mcap-protobuf-support missing: log not checked with the official reader)"
fi
