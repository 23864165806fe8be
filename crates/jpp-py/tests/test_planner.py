"""jpp.Planner on the bundled scene: against `jpp plan`, custom costs, errors."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading

import numpy as np
import pytest

import jpp

from conftest import SCENE, BundledScene, jpp_bin


@pytest.fixture(scope="module")
def plan(planner: jpp.Planner, scene: BundledScene) -> jpp.Plan:
    return planner.plan(scene.object, scene.place, scene.grasp, table=scene.table, task=scene.task, seed=0)


def test_plan_on_the_bundled_scene(plan: jpp.Plan, scene: BundledScene) -> None:
    assert plan.status == "success" and plan.succeeded and plan.reason == ""
    assert plan.planner == "joint"
    assert plan.q_grasp.shape == plan.q_place.shape == (7,)
    for pose in (plan.grasp_palm, plan.place_palm, plan.place_transform, plan.object_pose):
        assert pose.shape == (4, 4) and np.allclose(pose[3], [0, 0, 0, 1])
    # The task puts the object's centroid at the target (x, y): Eq. 6.
    assert np.linalg.norm(plan.object_pose[:2, 3] - scene.target[:2]) < 0.01
    assert 0 < plan.grasp_probability <= 1 and plan.place_likelihood > 0.9
    # The bundled scene has room for the object's full clearance (3 cm).
    assert plan.object_clearance == 0.03
    # The way down below the place was checked, at most 5 cm (the default).
    assert 0 <= plan.descent_allowance <= 0.05
    assert all(m.margin >= -1e-3 for m in plan.margins), plan.margins
    names = [s.name for s in plan.trajectory]
    assert names == ["to_pregrasp", "approach", "lift", "transfer", "descend", "retreat"]
    traj = plan.joint_trajectory()
    assert traj.shape[1] == 8 and np.all(np.diff(traj[:, 0]) >= 0)
    assert np.allclose(traj[0, 1:], jpp.Planner().home)
    for s in plan.trajectory:
        assert s.positions.shape == (len(s.times), 7)
    # The carried segments end at the place configuration.
    assert np.abs(plan.trajectory[4].positions[-1] - plan.q_place).max() < 1e-6
    assert plan.timings["total"] >= plan.timings["solve"] > 0


def test_same_plan_as_the_cli(plan: jpp.Plan, scene: BundledScene) -> None:
    t = scene.table_values
    out = subprocess.run(
        [
            str(jpp_bin()),
            "plan",
            "--object-cloud", str(SCENE / "object.ply"),
            "--place-cloud", str(SCENE / "place.ply"),
            "--grasp-cloud", str(SCENE / "grasp.ply"),
            "--table", ",".join(repr(v) for v in t),
            "--task", scene.task_arg,
            "--seed", "0",
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    cli = json.loads(out.stdout)
    ours = json.loads(plan.to_json())
    assert cli["status"] == ours["status"] == "success"
    assert np.abs(np.array(cli["q_grasp"]) - plan.q_grasp).max() < 1e-9
    assert np.abs(np.array(cli["q_place"]) - plan.q_place).max() < 1e-9
    assert ours["q_grasp"] == plan.q_grasp.tolist()


def test_protobuf_round_trip(plan: jpp.Plan) -> None:
    back = jpp.Plan.from_protobuf(plan.to_protobuf())
    assert back.to_json() == plan.to_json()
    with pytest.raises(jpp.InvalidInputError, match="jpp.v1.Plan"):
        jpp.Plan.from_protobuf(b"\xff\xff\xff")


def goal_cost(goal: np.ndarray) -> jpp.CustomCost:
    """Eq. 6 without its yaw term, in Python: ½|c − goal|², force c − goal."""

    def cost(pose: np.ndarray, points: np.ndarray) -> tuple[float, np.ndarray]:
        assert pose.shape == (4, 4) and points.shape[1] == 3
        d = pose[:3, 3] - goal
        return 0.5 * float(d @ d), np.concatenate([d, np.zeros(3)])

    return jpp.CustomCost(cost, alpha=100.0, name="goal")


def test_custom_cost_changes_the_placement(planner: jpp.Planner, scene: BundledScene) -> None:
    places = []
    for goal in (np.array([0.45, 0.30, 0.1]), np.array([0.45, 0.45, 0.1])):
        p = planner.plan(
            scene.object, scene.place, scene.grasp, table=scene.table, task=goal_cost(goal), plan_motion=False
        )
        assert p.status == "success", p.reason
        places.append(p.object_pose[:3, 3])
        assert np.linalg.norm(p.object_pose[:2, 3] - goal[:2]) < 0.01
    assert np.linalg.norm(places[0] - places[1]) > 0.1
    # The same cost as the built-in target task (yaw weight 0) gives the same placement.
    goal = np.array([0.45, 0.30, 0.1])
    builtin = planner.plan(
        scene.object, scene.place, scene.grasp, table=scene.table,
        task=jpp.TargetPose(goal, 0.0, yaw_weight=0.0), plan_motion=False,
    )
    assert np.linalg.norm(builtin.object_pose[:3, 3] - places[0]) < 1e-3


def eq6(goal: np.ndarray, yaw: float, w: float) -> jpp.CustomCost:
    """Eq. 6 whole, in Python: ½|c − c_t|² + ½ w sin²(ψ − ψ_t), ψ the yaw of the
    object's x axis; the torque is ∂H/∂ω for a world-frame rotation ω."""

    def cost(pose: np.ndarray, points: np.ndarray) -> tuple[float, np.ndarray]:
        d = pose[:3, 3] - goal
        e = pose[:3, 0]
        h2 = max(e[0] ** 2 + e[1] ** 2, 1e-12)
        psi = np.arctan2(e[1], e[0])
        dpsi = np.array([-e[0] * e[2] / h2, -e[1] * e[2] / h2, 1.0])
        torque = dpsi * 0.5 * w * np.sin(2 * (psi - yaw))
        return 0.5 * float(d @ d) + 0.5 * w * np.sin(psi - yaw) ** 2, np.concatenate([d, torque])

    return jpp.CustomCost(cost, alpha=100.0, name="eq6")


def rotate(pose: np.ndarray, w: np.ndarray) -> np.ndarray:
    """`pose` turned by the world-frame angle vector `w` about its origin (Rodrigues)."""
    a = np.linalg.norm(w)
    k = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]) / a
    r = np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k
    out = pose.copy()
    out[:3, :3] = r @ pose[:3, :3]
    return out


def test_custom_cost_gradient_convention() -> None:
    # The documented convention against central differences: translations
    # give the force, world-frame rotations about the origin the torque.
    cost = eq6(np.array([0.1, 0.2, 0.3]), 0.4, 0.5)
    pose = rotate(np.eye(4), np.array([0.1, -0.2, 1.1]))
    pose[:3, 3] = [0.4, -0.1, 0.2]
    pts = np.zeros((2, 3))
    h, g = cost.evaluate(pose, pts)
    e = 1e-6
    for k in range(3):
        a, b = pose.copy(), pose.copy()
        a[k, 3] += e
        b[k, 3] -= e
        assert (cost.evaluate(a, pts)[0] - cost.evaluate(b, pts)[0]) / (2 * e) == pytest.approx(g[k], abs=1e-6)
        dw = np.eye(3)[k] * e
        fd = (cost.evaluate(rotate(pose, dw), pts)[0] - cost.evaluate(rotate(pose, -dw), pts)[0]) / (2 * e)
        assert fd == pytest.approx(g[3 + k], abs=1e-6)


def test_custom_cost_with_torque_plans_as_the_builtin(planner: jpp.Planner, scene: BundledScene) -> None:
    # Eq. 6 with a strong yaw term, once built in and once from Python: the
    # solver must turn the object the same way, which it only does if the
    # binding hands the torque over as the built-in cost's.
    goal, yaw, w = np.array([0.45, 0.30, 0.1]), 0.6, 0.5
    builtin, custom = (
        planner.plan(
            scene.object, scene.place, scene.grasp, table=scene.table, task=task, plan_motion=False, place_weight=1.0
        )
        for task in (jpp.TargetPose(goal, yaw, w), eq6(goal, yaw, w))
    )
    assert builtin.status == custom.status == "success"
    # Positions a few millimetres apart at most: even with the placement
    # weighted 1 : 1 against the grasp (the paper's; the default, 0.5, is
    # shallower still) the target term is shallow near the optimum, and the
    # floating-point differences between the two costs let the multi-start
    # end on slightly different grasps. The yaw, which only the torque
    # turns (w = 0.5 makes its term steep), is the sharp check.
    assert np.linalg.norm(builtin.object_pose[:3, 3] - custom.object_pose[:3, 3]) < 5e-3

    def yaw_of(p: jpp.Plan) -> float:
        return float(np.arctan2(p.object_pose[1, 0], p.object_pose[0, 0]))

    assert abs(np.sin(yaw_of(builtin) - yaw_of(custom))) < 1e-2
    assert abs(np.sin(yaw_of(custom) - yaw)) < 0.1  # and it did turn towards the target yaw


def test_the_place_weight_trades_the_grasp_for_the_target(planner: jpp.Planner, scene: BundledScene) -> None:
    # −w_g ln F − w_p ln L: with the placement all but ignored the planner
    # takes its likeliest grasp; weighted heavily, it puts the object nearer
    # the target, with a grasp no likelier than that. The solves stop at a
    # tolerance, and from starts near the same grasp both may end within
    # 1 % of F of each other (0.780 and 0.783 on this scene): the test
    # allows that, not a worse grasp for the loose plan.
    goal = np.array([0.40, 0.25, 0.1])

    def plan(w: float) -> jpp.Plan:
        p = planner.plan(
            scene.object,
            scene.place,
            scene.grasp,
            table=scene.table,
            task=jpp.TargetPose(goal),
            plan_motion=False,
            place_weight=w,
        )
        assert p.status == "success", p.reason
        return p

    loose, tight = plan(0.01), plan(20.0)
    miss = {k: float(np.linalg.norm(p.object_pose[:2, 3] - goal[:2])) for k, p in (("loose", loose), ("tight", tight))}
    assert miss["tight"] < miss["loose"], miss
    assert loose.grasp_probability >= 0.99 * tight.grasp_probability, (loose, tight)
    for bad in (-1.0, float("nan")):
        with pytest.raises(jpp.InvalidInputError, match="place_weight"):
            planner.plan(scene.object, scene.place, table=scene.table, task=jpp.TargetPose(goal), place_weight=bad)


def test_cost_errors_raise(planner: jpp.Planner, scene: BundledScene) -> None:
    def raises(pose: np.ndarray, points: np.ndarray) -> tuple[float, np.ndarray]:
        raise ZeroDivisionError("my cost is broken")

    with pytest.raises(jpp.CostError, match="my cost is broken") as info:
        planner.plan(scene.object, scene.place, table=scene.table, task=jpp.CustomCost(raises), plan_motion=False)
    assert isinstance(info.value.__cause__, ZeroDivisionError)

    bad = jpp.CustomCost(lambda pose, points: (1.0, [0.0, 0.0]))
    with pytest.raises(jpp.CostError, match=r"shape \(6,\)"):
        planner.plan(scene.object, scene.place, table=scene.table, task=bad, plan_motion=False)
    with pytest.raises(jpp.InvalidInputError, match="callable"):
        jpp.CustomCost(3.0)  # type: ignore[arg-type]


def test_other_tasks_plan(planner: jpp.Planner, scene: BundledScene) -> None:
    for task in (jpp.Pack(), jpp.Inline((0.5, 0.35), 0.3), jpp.Stack((0.45, 0.3))):
        p = planner.plan(scene.object, scene.place, scene.grasp, table=scene.table, task=task, plan_motion=False)
        # Each ends with a status and a reason when it fails, never an exception.
        assert p.status in ("success", "infeasible", "unreachable", "no_path"), p.status
        assert p.succeeded == (p.reason == "")


def test_bad_input_raises_and_infeasible_does_not(planner: jpp.Planner, scene: BundledScene) -> None:
    nan = scene.object.copy()
    nan[7] = np.nan
    with pytest.raises(jpp.InvalidInputError, match="object_cloud: point 7 is not finite"):
        planner.plan(nan, scene.place, table=scene.table, task=scene.task)
    with pytest.raises(jpp.InvalidInputError, match=r"place_cloud must have shape \(N, 3\)"):
        planner.plan(scene.object, scene.place[:, :2], table=scene.table, task=scene.task)
    with pytest.raises(jpp.InvalidInputError, match="unknown planner 'greedy'"):
        planner.plan(scene.object, scene.place, table=scene.table, task=scene.task, planner="greedy")
    with pytest.raises(jpp.InvalidInputError, match="min < max"):
        planner.plan(scene.object, scene.place, table=(1, 1, 0, 0, 0), task=scene.task)
    with pytest.raises(jpp.InvalidInputError, match="task must be"):
        planner.plan(scene.object, scene.place, table=scene.table, task="pack")  # type: ignore[arg-type]
    with pytest.raises(jpp.InvalidInputError, match="deadline"):
        planner.plan(scene.object, scene.place, table=scene.table, task=scene.task, deadline=-1.0)
    with pytest.raises(jpp.InvalidInputError, match="too large"):
        planner.plan(scene.object, scene.place, table=scene.table, task=scene.task, deadline=1e20)
    with pytest.raises(jpp.InvalidInputError, match="seed"):
        planner.plan(scene.object, scene.place, table=scene.table, task=scene.task, seed=-1)
    with pytest.raises(jpp.InvalidInputError, match=r"start must have shape \(7,\)"):
        planner.plan(scene.object, scene.place, table=scene.table, task=scene.task, start=np.zeros(3))
    with pytest.raises(jpp.InvalidInputError, match=r"grasp_camera\[0\] is not finite"):
        planner.plan(scene.object, scene.place, scene.grasp, table=scene.table, task=scene.task,
                     camera=(0.0, 0.0, 1.0), grasp_camera=(np.nan, 0.0, 1.0), plan_motion=False)
    # A table out of the arm's reach is a plan that says so, not an exception.
    far = jpp.Table((2.5, 2.5), (3.0, 3.0), 0.0)
    p = planner.plan(scene.object, scene.place, table=far, task=jpp.TargetPose((2.75, 2.75, 0.1)), plan_motion=False)
    assert p.status in ("unreachable", "infeasible") and p.reason, p
    # No trajectory: no rows, but the columns of one (time and 7 joints).
    assert p.joint_trajectory().shape == (0, 8)
    assert jpp.Plan.from_protobuf(p.to_protobuf()).joint_trajectory().shape[0] == 0


def test_place_labels_are_checked_and_reach_the_scene(planner: jpp.Planner, scene: BundledScene) -> None:
    n = len(scene.place)
    with pytest.raises(jpp.InvalidInputError, match=f"place_labels has 3 labels for {n} points"):
        planner.plan(scene.object, scene.place, table=scene.table, task=scene.task, place_labels=[0, 1, 2])
    halves = np.zeros(n)
    halves[0] = 0.5
    with pytest.raises(jpp.InvalidInputError, match=r"place_labels\[0\] = 0.5 is not a label"):
        planner.plan(scene.object, scene.place, table=scene.table, task=scene.task, place_labels=halves)
    # One label for the whole cloud: one object, as without labels.
    one = np.zeros(n, dtype=np.uint32)
    labelled = planner.plan(
        scene.object, scene.place, scene.grasp, table=scene.table, task=scene.task, place_labels=one, plan_motion=False
    )
    plain = planner.plan(scene.object, scene.place, scene.grasp, table=scene.table, task=scene.task, plan_motion=False)
    assert labelled.status == "success" and labelled == plain
    # A labelled persistent scene: an object placed before its first plan
    # joins the model as one placed after it does (not as clutter the camera
    # saw), so both orders plan the same.
    s = jpp.Scene(scene.place, scene.table, scene.grasp, place_labels=one)
    s.placed(scene.object, labelled.place_transform)
    assert s.place_points == n + len(scene.object) and not s.sdf_built
    placed_first = planner.plan_in(s, scene.object, task=scene.task, plan_motion=False)
    t = jpp.Scene(scene.place, scene.table, scene.grasp, place_labels=one)
    assert planner.plan_in(t, scene.object, task=scene.task, plan_motion=False) == labelled
    t.placed(scene.object, labelled.place_transform)
    planned_first = planner.plan_in(t, scene.object, task=scene.task, plan_motion=False)
    assert placed_first == planned_first
    assert placed_first.succeeded or placed_first.reason
    # A placement in millimetres, before any plan: refused at once, as
    # after one, and the scene keeps what it had.
    mm = labelled.place_transform.copy()
    mm[:2, 3] *= 1000  # (x and y: a placement under the table top has its own message, below)
    # One a metre under the table top (another frame): none of it is above
    # the table, so it would add nothing; refused too.
    under = labelled.place_transform.copy()
    under[2, 3] -= 1.0
    for fresh_scene in (True, False):
        u = jpp.Scene(scene.place, scene.table, scene.grasp) if fresh_scene else t
        before = u.placed_objects
        with pytest.raises(jpp.InvalidInputError, match="max_voxels"):
            u.placed(scene.object, mm)
        with pytest.raises(jpp.InvalidInputError, match="above the table's plane band"):
            u.placed(scene.object, under)
        assert u.placed_objects == before


def test_planning_releases_the_gil(planner: jpp.Planner, scene: BundledScene) -> None:
    planning = threading.Event()
    done = threading.Event()
    result: list[jpp.Plan] = []

    def work() -> None:
        planning.set()
        result.append(planner.plan(scene.object, scene.place, table=scene.table, task=scene.task, plan_motion=False))
        done.set()

    t = threading.Thread(target=work)
    t.start()
    planning.wait()
    spins = 0
    # Python runs here during the plan only if the plan has let go of the GIL.
    while not done.is_set():
        spins += 1
    t.join()
    assert result and result[0].status == "success"
    assert spins > 1000, spins


# A plan whose Python cost blocks every worker thread that calls it, and,
# while they block, another call that needs rayon's global pool
# (`Sdf.occupied_voxels`). Before a plan with a Python cost ran on a pool of
# its own, the call waited for the blocked workers, and they for the cost's
# release, which this thread sends after the call: a hang (and, with a call
# that held the GIL, one whatever the cost did, since each call of the cost
# waits for the GIL). In a child process with a pool of 2 threads, so that
# the cost is entered on every worker, and so that a hang fails the test
# instead of the suite.
DEADLOCK_PROBE = """
import os, sys, threading
import numpy as np
import jpp
sys.path.insert(0, sys.argv[1])
from conftest import BundledScene
scene = BundledScene()
planner = jpp.Planner()
sdf = jpp.Sdf.from_cloud(scene.place, 0.01, [[0, -0.5, 0], [1, 0.5, 0.4]], truncation=0.05)
workers = int(os.environ["RAYON_NUM_THREADS"])
lock, gate, all_in, calls = threading.Lock(), threading.Event(), threading.Event(), [0]

def blocking(pose, points):
    with lock:
        calls[0] += 1
        if calls[0] >= workers:
            all_in.set()
    gate.wait()
    return 0.0, np.zeros(6)

t = threading.Thread(target=lambda: planner.plan(
    scene.object, scene.place, table=scene.table, task=jpp.CustomCost(blocking), plan_motion=False))
t.start()
assert all_in.wait(30), f"the cost was entered {calls[0]} times, not on {workers} threads at once"
print("occupied", sdf.occupied_voxels, flush=True)
gate.set()
t.join()
print("done", flush=True)
"""


def test_a_python_cost_does_not_starve_the_global_pool() -> None:
    here = os.path.dirname(os.path.abspath(__file__))
    out = subprocess.run(
        [sys.executable, "-c", DEADLOCK_PROBE, here],
        capture_output=True, text=True, timeout=60, env={**os.environ, "RAYON_NUM_THREADS": "2"},
    )
    assert out.returncode == 0, out.stderr
    assert "occupied" in out.stdout and out.stdout.strip().endswith("done"), out.stdout


def test_a_persistent_scene_takes_placements_without_rebuilding(planner: jpp.Planner, scene: BundledScene) -> None:
    s = jpp.Scene(scene.place, scene.table, scene.grasp)
    assert not s.sdf_built and s.placed_objects == 0
    first = planner.plan_in(s, scene.object, task=scene.task, plan_motion=False)
    assert first.status == "success" and s.sdf_built
    # The first plan is the one-off plan of the same scene.
    one_off = planner.plan(scene.object, scene.place, scene.grasp, table=scene.table, task=scene.task, plan_motion=False)
    assert first == one_off
    s.placed(scene.object, first.place_transform)
    assert s.placed_objects == 1 and s.place_points == len(scene.place) + len(scene.object) and s.sdf_built
    # The same object again, to the same target: the first copy now stands there.
    second = planner.plan_in(s, scene.object, task=scene.task, plan_motion=False)
    if second.succeeded:
        assert np.linalg.norm(second.object_pose[:2, 3] - first.object_pose[:2, 3]) > 0.03
    else:
        assert second.status in ("infeasible", "unreachable") and second.reason
    # It plans what a one-off plan of the scene with the placed object plans.
    moved = (first.place_transform[:3, :3] @ scene.object.T).T + first.place_transform[:3, 3]
    fresh = planner.plan(
        scene.object, np.vstack([scene.place, moved]), scene.grasp, table=scene.table, task=scene.task,
        plan_motion=False,
    )
    assert fresh.status == second.status
    if fresh.succeeded:
        assert np.linalg.norm(fresh.object_pose[:3, 3] - second.object_pose[:3, 3]) < 0.01
    with pytest.raises(jpp.InvalidInputError, match="not a rigid transform"):
        s.placed(scene.object, np.eye(4) * 2)
    assert s.placed_objects == 1


def test_ctrl_c_interrupts_a_plan(planner: jpp.Planner, scene: BundledScene) -> None:
    # A cost that blocks until released: the plan cannot end by itself, so a
    # KeyboardInterrupt that comes out while it is still blocked came from
    # the interrupted plan, not after it. One Ctrl-C, sent once the plan is
    # blocked in that cost, must do.
    # Python's own handler is installed here, as an interactive Python has
    # it: a process started in the background by a non-interactive shell
    # (`cmd &`) inherits SIGINT ignored, and Python then installs no handler,
    # so the signal would be dropped before jpp could see it. That is what
    # failed this test in two CI runs on 2026-12-24 (CI started with `&`).
    gate = threading.Event()
    entered = threading.Event()
    done = threading.Event()

    def blocking(pose: np.ndarray, points: np.ndarray) -> tuple[float, np.ndarray]:
        entered.set()
        gate.wait()
        return 0.0, np.zeros(6)

    def interrupt() -> None:
        while not done.is_set():
            if entered.wait(0.05):
                os.kill(os.getpid(), signal.SIGINT)
                return

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    kill = threading.Thread(target=interrupt, daemon=True)
    safety = threading.Timer(30, gate.set)  # never hang the suite
    kill.start()
    safety.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            planner.plan(scene.object, scene.place, table=scene.table, task=jpp.CustomCost(blocking), plan_motion=False)
        assert not gate.is_set(), "plan() returned only once its cost was released"
    finally:
        done.set()
        gate.set()
        safety.cancel()
        kill.join()
        signal.signal(signal.SIGINT, previous)
    assert planner.plan(scene.object, scene.place, table=scene.table, task=scene.task, plan_motion=False).succeeded
