#!/usr/bin/env bash
# The workspace's API docs with rustdoc warnings as errors (broken intra-doc
# links, stray HTML). Not part of scripts/test.sh: rustdoc needs a check
# build of every dependency, a second compile of all of them that a cold CI
# run cannot afford (docs/ci.md). Run it before committing doc changes.
set -euo pipefail
cd "$(dirname "$0")/.."
RUSTDOCFLAGS="-D warnings" cargo doc --locked --workspace --no-deps --quiet
echo "API docs: no rustdoc warnings"
