#!/usr/bin/env python3
"""Say which feature pins crates/jpp-py/Cargo.toml needs (a diagnostic).

maturin builds crates/jpp-py alone, and cargo resolves a dependency's
features over the packages it is asked to build, separately for code and for
build scripts and proc macros. Where jpp-py's graph on its own turns on other
features of a shared crate than the test build does, that crate and every
crate above it is compiled a second time; scripts/check_build_reuse.py (in
scripts/test.sh) fails then. This script says where, without building: it
compares cargo's unit graphs of the two builds (`--unit-graph`, unstable in
cargo, reached here through cargo's channel override; fine for a diagnostic,
which is why CI does not run it) and prints the deepest units of the wheel's
build that the test build does not have, with the features and dependencies
that differ. The fix is a pin in jpp-py's Cargo.toml with exactly the test
build's features (`default-features = false` where the test build has no
`default`), under [dependencies] for code and [build-dependencies] for build
scripts and proc macros.
"""

import json
import os
import subprocess
import sys

TEST_BUILD = ["cargo", "test", "--locked", "--no-run", "--all-targets"]
WHEEL = ["cargo", "rustc", "--locked", "--profile", "dev", "--manifest-path",
         "crates/jpp-py/Cargo.toml", "--lib", "--crate-type", "cdylib"]


def unit_graph(command):
    env = dict(os.environ, __CARGO_TEST_CHANNEL_OVERRIDE_DO_NOT_USE_THIS="nightly")
    out = subprocess.run([*command, "--unit-graph", "-Z", "unstable-options"], env=env,
                         check=True, capture_output=True, text=True).stdout
    units = json.loads(out)["units"]
    keys = [None] * len(units)

    def key(i):
        if keys[i] is None:
            u = units[i]
            profile = {k: v for k, v in u["profile"].items() if k != "name"}
            keys[i] = (u["pkg_id"].split("#")[-1], u["target"]["name"], u["mode"],
                       tuple(u["features"]), json.dumps(profile, sort_keys=True),
                       tuple(sorted(key(d["index"]) for d in u["dependencies"])))
        return keys[i]

    for i in range(len(units)):
        key(i)
    return units, keys


def label(key):
    return f"{key[0]} [{', '.join(key[3])}]"


def main():
    _, test_keys = unit_graph(TEST_BUILD)
    units, keys = unit_graph(WHEEL)
    known = set(test_keys)
    ours = lambda i: units[i]["pkg_id"].startswith("path+")  # noqa: E731
    new = [i for i in range(len(units)) if keys[i] not in known and not ours(i)]
    roots = [i for i in new if all(keys[d["index"]] in known or ours(d["index"])
                                   for d in units[i]["dependencies"])]
    stale = 0
    for i in roots:
        k = keys[i]
        alike = [t for t in test_keys if t[:2] == k[:2]]
        if not alike:
            continue  # a crate only the extension uses (pyo3, ...): built for it anyway
        stale += 1
        print(f"the wheel builds {label(k)}; the test build has {[label(t) for t in alike]}")
        for t in alike:
            if t[:5] == k[:5]:
                print(f"  same features, other dependencies: the wheel's "
                      f"{[label(d) for d in set(k[5]) - set(t[5])]}, the test build's "
                      f"{[label(d) for d in set(t[5]) - set(k[5])]}")
    if stale:
        print(f"{stale} units of the wheel's build are not the test build's: pin features "
              "in crates/jpp-py/Cargo.toml (see this script's docstring)")
        return 1
    print(f"the wheel's build reuses the test build ({len(new)} units of its own, "
          "pyo3 and the crates only it uses)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
