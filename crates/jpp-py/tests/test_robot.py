"""jpp.Robot: FK against the Rust CLI (`jpp fk`), IK round trips, errors."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

import jpp

from conftest import REPO, jpp_bin

URDF = REPO / "assets" / "robots" / "iiwa7_reflex" / "iiwa7_reflex.urdf"


def quat_of(r: np.ndarray) -> np.ndarray:
    """A unit quaternion (x, y, z, w) of a rotation matrix, w ≥ 0 (trace form; fine away from 180°)."""
    w = np.sqrt(max(0.0, 1 + np.trace(r))) / 2
    return np.array([(r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w), (r[1, 0] - r[0, 1]) / (4 * w), w])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fk_matches_the_cli(seed: int) -> None:
    robot = jpp.Robot.from_urdf(URDF, "iiwa_link_0", "iiwa_link_ee")
    rng = np.random.default_rng(seed)
    q = rng.uniform(robot.lower, robot.upper) * 0.8
    x = robot.fk(q)
    out = subprocess.run(
        [str(jpp_bin()), "fk", "--urdf", str(URDF), "--q", ",".join(repr(float(v)) for v in q)],
        check=True,
        capture_output=True,
        text=True,
    )
    cli = json.loads(out.stdout)
    assert cli["joints"] == robot.joint_names
    assert np.abs(x[:3, 3] - cli["position"]).max() < 1e-12
    qc = np.array(cli["quaternion"])
    qp = quat_of(x[:3, :3])
    assert min(np.abs(qp - qc).max(), np.abs(qp + qc).max()) < 1e-9
    assert np.allclose(x[3], [0, 0, 0, 1]) and np.allclose(x[:3, :3].T @ x[:3, :3], np.eye(3))


def test_bundled_is_the_shipped_urdf() -> None:
    a, b = jpp.Robot.bundled(), jpp.Robot.from_urdf(URDF, "iiwa_link_0", "iiwa_link_ee")
    q = np.linspace(-1, 1, 7)
    assert a.dof == b.dof == 7
    assert np.array_equal(a.fk(q), b.fk(q))
    assert np.array_equal(a.lower, b.lower) and np.array_equal(a.upper, b.upper)


def test_ik_reaches_poses_fk_produced() -> None:
    robot = jpp.Robot.bundled()
    rng = np.random.default_rng(4)
    for _ in range(3):
        target = robot.fk(rng.uniform(robot.lower, robot.upper) * 0.7)
        q = robot.ik(target)
        assert np.all(q >= robot.lower) and np.all(q <= robot.upper)
        x = robot.fk(q)
        assert np.abs(x[:3, 3] - target[:3, 3]).max() < 1e-4
        assert np.abs(x[:3, :3] - target[:3, :3]).max() < 1e-3
    # Position-only IK takes a (3,) target.
    p = np.array([0.4, 0.2, 0.6])
    assert np.abs(robot.fk(robot.ik(p))[:3, 3] - p).max() < 1e-4


def test_errors_are_mapped() -> None:
    robot = jpp.Robot.bundled()
    with pytest.raises(jpp.UnreachableError, match="no IK solution"):
        robot.ik(np.array([3.0, 0.0, 0.5]), restarts=2)
    with pytest.raises(jpp.InvalidInputError, match=r"q must have shape \(7,\)"):
        robot.fk(np.zeros(6))
    # A negative count is a JppError naming it, not pyo3's bare OverflowError.
    with pytest.raises(jpp.InvalidInputError, match="restarts"):
        robot.ik(np.array([0.4, 0.2, 0.6]), restarts=-1)
    with pytest.raises(jpp.InvalidInputError, match="rng_seed"):
        robot.ik(np.array([0.4, 0.2, 0.6]), rng_seed=2**64)
    with pytest.raises(jpp.InvalidInputError, match="not finite"):
        robot.fk([0, 0, np.nan, 0, 0, 0, 0])
    with pytest.raises(jpp.InvalidInputError, match="not a rigid transform"):
        robot.ik(np.eye(4) * 2)
    with pytest.raises(jpp.RobotModelError, match="no link named 'nope'"):
        jpp.Robot.from_urdf(URDF, "iiwa_link_0", "nope")
    with pytest.raises(jpp.RobotModelError):
        jpp.Robot.from_urdf(REPO / "README.md", "a", "b")
    with pytest.raises(jpp.JppError):
        jpp.Robot.from_urdf(REPO / "no-such.urdf", "a", "b")
