"""Adds the prior mixture's log-density, computed by PyTorch from the
network's raw output with the training code's own unpacking, at the
reference grasps to models/grasp_reference.json, so the Rust mixture
(`GraspModel::prior`, `Mixture::log_density`) is checked end to end.
train_grasp.py does the same when it exports; this script brings an
existing export up to date.

    python training/add_density_reference.py models
"""

import json
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
from train_grasp import density_reference  # noqa: E402


def main():
    d = sys.argv[1]
    ref = json.load(open(os.path.join(d, "grasp_reference.json")))
    meta = json.load(open(os.path.join(d, "grasp_prior.json")))
    ref["mixture_log_density"] = density_reference(ref, meta)
    json.dump(ref, open(os.path.join(d, "grasp_reference.json"), "w"))
    print(ref["mixture_log_density"])


if __name__ == "__main__":
    main()
