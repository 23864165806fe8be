#!/usr/bin/env bash
# The daemon as a user runs it: `jpp serve` on a loopback port (multicast
# scouting off, as by default), the plan_client example sends the bundled
# scene and asks for a plan, SIGTERM stops the daemon, and its MCAP log is
# read by the official MCAP Python reader (the `mcap` and
# `mcap-protobuf-support` Python packages, installed here with pip into the
# build's own virtual environment or the active one: scripts/python_env.sh).
# Writes out/serve/.
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/python_env.sh
pip_install mcap==1.6.0 mcap-protobuf-support==0.6.0
rm -rf out/serve && mkdir -p out/serve
# All binaries and examples, as in scripts/demo.sh (one build for CI).
cargo build --locked --quiet --bins --examples
target="${CARGO_TARGET_DIR:-target}/debug"
# A free loopback port, asked of the OS; another process may take it
# before the daemon binds it, so the daemon is started until it listens
# (three ports at most), and the client runs only once it does: once the
# daemon has said so (its "jpp serve: daemon ... on" line comes after the
# Zenoh session is open and its SIGTERM handler installed; a connect to
# the port would not tell it from the process that took the port).
for attempt in 1 2 3; do
    port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])' 2>/dev/null || echo $((17446 + attempt)))
    endpoint="tcp/127.0.0.1:$port"
    "$target/jpp" serve --listen "$endpoint" --namespace smoke --log-dir out/serve/logs 2> out/serve/serve.log &
    pid=$!
    listening=0
    for _ in $(seq 600); do
        kill -0 "$pid" 2>/dev/null || break
        if grep -q "^jpp serve: daemon .* on " out/serve/serve.log; then listening=1; break; fi
        sleep 0.1
    done
    [ "$listening" = 1 ] && break
    if kill -0 "$pid" 2>/dev/null; then
        echo "the daemon did not listen on $endpoint within 60 s" >&2
        kill -KILL "$pid" 2>/dev/null || true
    elif grep -q "Address already in use" out/serve/serve.log && [ "$attempt" -lt 3 ]; then
        echo "port $port was taken before the daemon bound it; trying another" >&2
        wait "$pid" || true
        continue
    else
        echo "the daemon exited before it listened on $endpoint" >&2
    fi
    cat out/serve/serve.log >&2
    exit 1
done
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
"$py" scripts/check_mcap.py out/serve/logs/*.mcap
