#!/usr/bin/env python3
"""Fail when a step of scripts/test.sh compiled a dependency a second time.

CI builds the workspace once (`cargo test --no-run --all-targets`); the demo,
the daemon smoke test and maturin's build of crates/jpp-py must reuse that
build. Cargo compiles a dependency again, under a new hash, when a later
command resolves it differently: other features (cargo unifies features over
the packages it is asked to build, and maturin builds jpp-py alone), another
profile, or another selection of build-time crates. On a cold CI machine that
second build was a quarter of an hour.

Usage: check_build_reuse.py MARKER, where MARKER is a file touched before the
test build. Every library under target/debug/deps written after MARKER must
be one the test build made, unless it is a crate the test build does not use
at all (pyo3, numpy, ...). On failure it names the crates. The usual fixes:
a feature pin in crates/jpp-py/Cargo.toml (scripts/check_features.py names
them), or building the test build's selection (`--bins --examples`, not
`-p NAME`) in a script.
"""

import json
import os
import re
import subprocess
import sys

LIB = re.compile(r"^lib(?P<name>\w+?)-(?P<hash>[0-9a-f]{16})\.(rlib|rmeta|so)$")


def test_build_artifacts():
    """File names of the test build's libraries, and the crate names they are for."""
    out = subprocess.run(
        ["cargo", "test", "--locked", "--no-run", "--all-targets", "--message-format", "json"],
        check=True, capture_output=True, text=True,
    ).stdout
    files, crates = set(), set()
    for line in out.splitlines():
        if not line.startswith("{"):
            continue
        message = json.loads(line)
        if message.get("reason") != "compiler-artifact":
            continue
        for path in message["filenames"]:
            name = os.path.basename(path)
            match = LIB.match(name)
            if match:
                files.add(name)
                crates.add(match["name"])
    return files, crates


def main():
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    since = os.path.getmtime(sys.argv[1])
    deps = os.path.join(os.environ.get("CARGO_TARGET_DIR", "target"), "debug", "deps")
    files, crates = test_build_artifacts()
    again = {}
    for name in sorted(os.listdir(deps)):
        match = LIB.match(name)
        if not match or name in files or match["name"] not in crates:
            continue
        if match["name"].startswith("jpp") or os.path.getmtime(os.path.join(deps, name)) < since:
            continue  # the workspace's own crates, or left from an earlier run
        again.setdefault(match["name"], []).append(name)
    if again:
        print(f"{len(again)} dependencies were compiled again after the test build:", file=sys.stderr)
        for crate, names in sorted(again.items()):
            print(f"  {crate}: {', '.join(names)}", file=sys.stderr)
        print("usual causes: features (run scripts/check_features.py) or a `cargo build -p`;"
              " see this script's docstring", file=sys.stderr)
        return 1
    print(f"one build: every dependency compiled after the test build was one it made"
          f" ({len(files)} libraries)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
