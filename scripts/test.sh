#!/usr/bin/env bash
# The whole test suite, exactly as CI runs it (.ci/run calls this):
# formatting, lints, unit + integration + end-to-end tests, doc tests, the
# API docs without rustdoc warnings, and
# the README's demo and the daemon as smoke tests, then the Python package
# (its wheel built by maturin, pytest, stubs). Needs the Rust toolchain and
# Python 3 with pip (the Python steps install their packages).
set -euo pipefail
cd "$(dirname "$0")/.."

step() { printf '\n==> %s\n' "$*"; }
need() {
    if ! cargo "$1" --version >/dev/null 2>&1; then
        echo "error: 'cargo $1' is missing; install it with: rustup component add $2" >&2
        exit 1
    fi
}
need fmt rustfmt
need clippy clippy

step "cargo fmt --check"
cargo fmt --all -- --check

step "cargo clippy (warnings are errors)"
cargo clippy --locked --workspace --all-targets -- -D warnings

step "tests"
if cargo nextest --version >/dev/null 2>&1; then
    cargo nextest run --locked --no-fail-fast
else
    echo "(cargo-nextest not found; using cargo test)"
    cargo test --locked --lib --bins --tests --no-fail-fast
fi

step "doc tests"
cargo test --locked --doc

step "API docs (rustdoc warnings are errors: broken links, stray HTML)"
RUSTDOCFLAGS="-D warnings" cargo doc --locked --workspace --no-deps --quiet

step "demo (README quickstart)"
bash scripts/demo.sh

step "daemon: jpp serve, a client over Zenoh, SIGTERM, the MCAP log read by the official reader"
bash scripts/daemon_smoke.sh

step "python: the jpp package (pyo3 bindings, Zenoh client, type stubs)"
bash scripts/python_test.sh
