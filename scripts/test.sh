#!/usr/bin/env bash
# The whole test suite, exactly as CI runs it (.ci/run calls this):
# formatting, clippy lints, unit + integration + end-to-end tests, doc tests,
# the README's demo and the daemon as smoke tests, then the Python package
# (its wheel built by maturin, pytest, stubs). Needs the Rust toolchain with
# rustfmt and clippy, and Python 3 with pip (the Python steps install their
# packages). The API docs are checked by scripts/doc_check.sh, not here (see
# docs/ci.md: it would compile every dependency a second time).
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> %s (%s)\n' "$*" "$(date +%T)"; }
need() {
    if ! cargo "$1" --version >/dev/null 2>&1; then
        echo "error: 'cargo $1' is missing; install it with: rustup component add $2" >&2
        exit 1
    fi
}
need fmt rustfmt
need clippy clippy

# Clippy runs inside the one build of the workspace instead of as `cargo
# clippy`, whose check build would compile every dependency a second time
# (about a quarter of a cold CI run). `cargo clippy` does the same thing:
# clippy-driver as the compiler of the workspace's own crates, CLIPPY_ARGS
# its arguments ("-D warnings"). Every cargo command below, maturin's
# included, sees the same two variables, so they all share the build.
export RUSTC_WORKSPACE_WRAPPER="$(rustc --print sysroot)/bin/clippy-driver"
export CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__"

step "cargo fmt --check"
cargo fmt --all -- --check

step "build every target, clippy's lints on (warnings are errors)"
marker="${CARGO_TARGET_DIR:-target}/.test-sh-started"
mkdir -p "$(dirname "$marker")" && touch "$marker"
cargo test --locked --no-run --all-targets

step "tests"
if cargo nextest --version >/dev/null 2>&1; then
    cargo nextest run --locked --no-fail-fast
else
    echo "(cargo-nextest not found; using cargo test)"
    cargo test --locked --lib --bins --tests --no-fail-fast
fi

step "doc tests"
cargo test --locked --doc

step "demo (README quickstart)"
bash scripts/demo.sh

step "daemon: jpp serve, a client over Zenoh, SIGTERM, the MCAP log read by the official reader"
bash scripts/daemon_smoke.sh

step "python: the jpp package (pyo3 bindings, Zenoh client, type stubs)"
bash scripts/python_test.sh

step "one build: maturin's build of jpp-py reused the test build's dependencies"
python3 scripts/check_build_reuse.py "$marker"
