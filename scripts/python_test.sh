#!/usr/bin/env bash
# The Python package: build the wheel of crates/jpp-py (dev profile, sharing
# the build cache with `cargo test`), install it, check its type stubs
# against the extension and run its pytest suite (which starts a daemon on
# loopback). Installs what it needs with pip (crates/jpp-py/requirements-dev.txt)
# into the build's own virtual environment, or the active one
# (scripts/python_env.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/python_env.sh
pip_install -r crates/jpp-py/requirements-dev.txt

target="${CARGO_TARGET_DIR:-target}"
wheels="$target/wheels/jpp"
rm -rf "$wheels"
"$py" -m maturin build --manifest-path crates/jpp-py/Cargo.toml --profile dev --interpreter "$py" --out "$wheels" --quiet
pip_install --force-reinstall --no-deps "$wheels"/jpp-*.whl

# The daemon binary the client tests start (all binaries and examples, as
# in scripts/demo.sh, so that the build is the one `cargo test` made).
cargo build --locked --quiet --bins --examples
export JPP_BIN="$target/debug/jpp"

# The stubs against the installed extension, then the package and tests typed.
"$py" -m mypy.stubtest jpp._jpp
(cd crates/jpp-py && "$py" -m mypy python/jpp tests)
"$py" -m pytest -q -p no:cacheprovider crates/jpp-py/tests "$@"
