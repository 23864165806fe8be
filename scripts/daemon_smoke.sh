#!/usr/bin/env bash
# The daemon as a user runs it: `jpp serve` on a loopback port (multicast
# scouting off, as by default), the plan_client example sends the bundled
# scene and asks for a plan, SIGTERM stops the daemon, and its MCAP log is
# read by the official MCAP Python reader (the `mcap` and
# `mcap-protobuf-support` Python packages, installed here with pip).
# Writes out/serve/.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m pip install --quiet --disable-pip-version-check --root-user-action=ignore \
    mcap==1.6.0 mcap-protobuf-support==0.6.0
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])' 2>/dev/null || echo 17447)
endpoint="tcp/127.0.0.1:$port"
rm -rf out/serve && mkdir -p out/serve
# All binaries and examples, as in scripts/demo.sh (one build for CI).
cargo build --locked --quiet --bins --examples
target="${CARGO_TARGET_DIR:-target}/debug"
"$target/jpp" serve --listen "$endpoint" --namespace smoke --log-dir out/serve/logs 2> out/serve/serve.log &
pid=$!
# Stops the daemon, waits for it (at most 60 s) and shows its log: on the
# way out after a failure, and as the test itself after the plan.
stop() {
    kill -TERM "$pid" 2>/dev/null || true
    local status=0
    timeout 60 tail --pid="$pid" -f /dev/null || { echo "the daemon did not stop within 60 s of SIGTERM" >&2; kill -KILL "$pid" 2>/dev/null || true; status=1; }
    wait "$pid" || status=$?
    cat out/serve/serve.log >&2
    return "$status"
}
trap 'trap - EXIT; stop || true' EXIT
"$target/examples/plan_client" "$endpoint" smoke
trap - EXIT
stop
python3 scripts/check_mcap.py out/serve/logs/*.mcap
