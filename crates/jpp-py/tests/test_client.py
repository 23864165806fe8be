"""jpp.client.PlannerClient against `jpp serve` started on loopback."""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import jpp
from jpp import proto
from jpp.client import DaemonError, InvalidRequestError, NoDaemonError, PlannerClient, cloud_message, pose_message

import conftest
from conftest import BundledScene, Daemon, start_daemon


@pytest.fixture(scope="module")
def client(daemon: Daemon) -> Iterator[PlannerClient]:
    c = PlannerClient(namespace=daemon.namespace, connect=[daemon.endpoint])
    yield c
    c.close()


def test_status(client: PlannerClient) -> None:
    (s,) = client.status()
    assert s.namespace == "pytest" and s.daemon_id and s.workers >= 1
    assert s.version == jpp.__version__


def test_inline_plan_is_the_in_process_plan(client: PlannerClient, planner: jpp.Planner, scene: BundledScene) -> None:
    remote = client.plan(
        scene.object, scene.task, place_cloud=scene.place, grasp_cloud=scene.grasp, table=scene.table, seed=3
    )
    local = planner.plan(scene.object, scene.place, scene.grasp, table=scene.table, task=scene.task, seed=3)
    assert isinstance(remote, jpp.Plan)
    assert remote.status == local.status == "success"
    # The clouds travel as float32; the bundled ones are float32 already, so
    # the daemon plans exactly what the in-process planner does.
    assert np.array_equal(remote.q_grasp, local.q_grasp)
    assert np.array_equal(remote.q_place, local.q_place)
    assert np.array_equal(remote.place_transform, local.place_transform)
    assert np.array_equal(remote.joint_trajectory(), local.joint_trajectory())


def test_place_labels_travel_with_the_cloud(client: PlannerClient, planner: jpp.Planner, scene: BundledScene) -> None:
    labels = (scene.place[:, 0] > np.median(scene.place[:, 0])).astype(np.uint32)
    remote = client.plan(
        scene.object, scene.task, place_cloud=scene.place, table=scene.table, place_labels=labels, plan_motion=False
    )
    local = planner.plan(
        scene.object, scene.place, table=scene.table, task=scene.task, place_labels=labels, plan_motion=False
    )
    assert remote.status == local.status == "success"
    assert np.array_equal(remote.q_place, local.q_place)
    msg = cloud_message(scene.place, None, "place_cloud", labels)
    assert len(msg.labels) == 4 * len(scene.place)
    with pytest.raises(jpp.InvalidInputError, match="one per point"):
        cloud_message(scene.place, None, "place_cloud", labels[:-1])
    with pytest.raises(jpp.InvalidInputError, match="whole numbers"):
        cloud_message(scene.place, None, "place_cloud", labels - 2.5)
    with pytest.raises(jpp.InvalidInputError, match="without place_cloud"):
        client.update_scene("labels", place_labels=labels)


def test_persistent_scene_and_placement(client: PlannerClient, scene: BundledScene) -> None:
    info = client.update_scene("shelf", place_cloud=scene.place, grasp_cloud=scene.grasp, table=scene.table)
    assert (info.scene_id, info.place_points, info.grasp_points) == ("shelf", len(scene.place), len(scene.grasp))
    assert not info.sdf_built
    plan = client.plan(scene.object, scene.task, scene_id="shelf", plan_motion=False)
    assert plan.status == "success" and plan.trajectory == []
    info = client.update_scene("shelf", placed=(scene.object, plan.place_transform))
    assert info.placed_objects == 1 and info.sdf_built
    # The placed object now occupies the target: the next one goes elsewhere.
    again = client.plan(scene.object, jpp.Pack(), scene_id="shelf", plan_motion=False)
    assert again.status in ("success", "infeasible", "unreachable"), again.reason
    if again.succeeded:
        assert np.linalg.norm(again.object_pose[:2, 3] - plan.object_pose[:2, 3]) > 0.03
    assert client.update_scene("shelf").placed_objects == 1  # no ops: the info
    assert client.update_scene("shelf", delete=True).deleted
    with pytest.raises(DaemonError, match="CODE_NOT_FOUND"):
        client.update_scene("shelf")


def test_streamed_clouds_update_the_scene(client: PlannerClient, scene: BundledScene) -> None:
    client.update_scene("streamed", table=scene.table)
    client.stream_cloud("streamed", "place", scene.place)
    client.stream_cloud("streamed", "grasp", scene.grasp[:1000])
    deadline = time.monotonic() + 10
    while True:  # published, not answered: watch the daemon's status
        (s,) = client.status()
        info = {x.scene_id: x for x in s.scenes}.get("streamed")
        if info is not None and (info.place_points, info.grasp_points) == (len(scene.place), 1000):
            break
        assert time.monotonic() < deadline, info
        time.sleep(0.05)
    assert client.plan(scene.object, scene.task, scene_id="streamed", plan_motion=False).succeeded
    with pytest.raises(jpp.InvalidInputError, match="role"):
        client.stream_cloud("streamed", "object", scene.object)


def test_raw_messages(client: PlannerClient, scene: BundledScene) -> None:
    from jpp.client import cloud_message

    req = proto.PlanRequest(request_id="raw-1", skip_motion=True)
    req.object.CopyFrom(cloud_message(scene.object))
    req.inline_scene.place.CopyFrom(cloud_message(scene.place))
    req.inline_scene.table.CopyFrom(proto.Table(min_x=0.25, min_y=0.1, max_x=0.75, max_y=0.6, z=0.0))
    req.task.inline.x, req.task.inline.y, req.task.inline.angle = 0.5, 0.35, 0.0
    resp = client.plan_request(req)
    assert resp.request_id == "raw-1" and resp.daemon_id
    assert resp.status.code == proto.Code.Value("CODE_OK")
    plan = jpp.Plan.from_protobuf(resp.plan.SerializeToString())
    assert plan.planner == "joint" and plan.status == proto.PlanStatus.Name(resp.plan.status)[12:].lower()


def test_pose_message_round_trips() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        x, y, z, w = q
        r = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )
        t = np.eye(4)
        t[:3, :3], t[:3, 3] = r, rng.normal(size=3)
        m = pose_message(t)
        got = np.array([m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w])
        assert min(np.abs(got - q).max(), np.abs(got + q).max()) < 1e-12
    # Not rigid: a scaled rotation, a mirror, a projective last row.
    for bad in (np.eye(4) * 2, np.diag([1.0, 1.0, -1.0, 1.0]), np.vstack([np.eye(4)[:3], [0.0, 0.0, 0.1, 1.0]])):
        with pytest.raises(jpp.InvalidInputError, match="not a rigid transform"):
            pose_message(bad)


def test_a_plan_is_waited_for_until_its_deadline_or_the_daemons_default(client: PlannerClient) -> None:
    from jpp.client import _plan_wait

    assert _plan_wait(60.0, 0.0, 30.0) == 60.0
    assert _plan_wait(60.0, 0.0, 120.0) == 125.0  # a daemon configured to plan longer
    assert _plan_wait(60.0, 90.0, 30.0) == 95.0  # the request's own deadline wins
    assert _plan_wait(60.0, 0.0, 0.0) == 60.0  # a daemon that does not say
    for refused in (-1.0, float("nan"), float("inf")):
        assert _plan_wait(60.0, refused, 30.0) == 60.0
    # The daemon says its default (the test daemon's is the configured 30 s).
    (status,) = client.status()
    assert status.default_deadline_s == 30.0


def test_a_daemon_shutting_down_does_not_fail_a_scene_update_the_others_applied() -> None:
    from jpp.client import _update_reply

    ok, bad, leaving = (proto.Code.Value(c) for c in ("CODE_OK", "CODE_INVALID_ARGUMENT", "CODE_UNAVAILABLE"))
    assert _update_reply([leaving, ok]) == 1
    assert _update_reply([ok, leaving, bad]) == 2
    assert _update_reply([ok, ok]) == 0
    assert _update_reply([leaving, leaving]) == 0
    missing = proto.Code.Value("CODE_NOT_FOUND")
    assert _update_reply([missing, ok], reading=True) == 1
    assert _update_reply([missing, ok]) == 0


def test_errors(client: PlannerClient, daemon: Daemon, scene: BundledScene) -> None:
    (before,) = client.status()
    nan = scene.object.copy()
    nan[3, 1] = np.nan
    with pytest.raises(InvalidRequestError, match="object cloud: point 3") as info:
        client.plan(nan, scene.task, place_cloud=scene.place, table=scene.table)
    assert isinstance(info.value, jpp.InvalidInputError) and info.value.code == "CODE_INVALID_ARGUMENT"
    with pytest.raises(DaemonError) as not_found:
        client.plan(scene.object, scene.task, scene_id="no-such-scene")
    assert not_found.value.code == "CODE_NOT_FOUND"
    with pytest.raises(jpp.InvalidInputError, match="in-process only"):
        client.plan(scene.object, jpp.CustomCost(lambda p, x: (0.0, np.zeros(6))), scene_id="x")  # type: ignore[arg-type]
    with pytest.raises(jpp.InvalidInputError, match="not both"):
        client.plan(scene.object, scene.task, scene_id="x", table=scene.table)
    with pytest.raises(InvalidRequestError, match="point 0"):
        client.update_scene("bad", place_cloud=np.full((2, 3), np.inf))
    # Refused before sending, as a JppError, not a protobuf or IndexError.
    with pytest.raises(jpp.InvalidInputError, match="seed"):
        client.plan(scene.object, scene.task, place_cloud=scene.place, table=scene.table, seed=-1)
    for deadline in (-1.0, float("nan")):
        with pytest.raises(jpp.InvalidInputError, match="deadline"):
            client.plan(scene.object, scene.task, place_cloud=scene.place, table=scene.table, deadline=deadline)
    with pytest.raises(jpp.InvalidInputError, match="table"):
        client.plan(scene.object, scene.task, place_cloud=scene.place, table=(0.2, 0.1, 0.8, 0.6))
    # The daemon refuses a deadline too large for a duration, and a
    # picked radius that is not a number.
    with pytest.raises(InvalidRequestError, match="too large"):
        client.plan(scene.object, scene.task, place_cloud=scene.place, table=scene.table, deadline=1e20)
    with pytest.raises(InvalidRequestError, match="radius"):
        client.update_scene("bad", picked=(scene.object, float("nan")))
    # The daemon is still serving, and answered each of the five it was sent.
    (after,) = client.status()
    assert after.requests_served == before.requests_served + 5


def test_no_daemon(daemon: Daemon, scene: BundledScene) -> None:
    with PlannerClient(namespace="nobody", connect=[daemon.endpoint], status_timeout=0.3, retry_for=0.3) as c:
        assert c.statuses() == []
        with pytest.raises(NoDaemonError, match="namespace 'nobody'"):
            c.status()
        with pytest.raises(NoDaemonError):
            c.plan(scene.object, scene.task, place_cloud=scene.place, table=scene.table)
        with pytest.raises(NoDaemonError):
            c.update_scene("s", table=scene.table)
    with pytest.raises(jpp.InvalidInputError, match="namespace"):
        PlannerClient(namespace="a/b")


def test_waits_for_the_deadline_not_just_the_timeout(client: PlannerClient, scene: BundledScene) -> None:
    # A client timeout far below a plan's time: the request's deadline (plus
    # a margin) is what it waits for, and nothing is sent twice.
    (before,) = client.status()
    quick = PlannerClient(namespace=client.namespace, connect=[client_endpoint(client)], timeout=0.01)
    with quick:
        plan = quick.plan(scene.object, scene.task, place_cloud=scene.place, table=scene.table, deadline=30.0)
    assert plan.status == "success"
    (after,) = client.status()
    assert after.requests_served == before.requests_served + 1


def client_endpoint(client: PlannerClient) -> str:
    return client.endpoints[0]


def test_two_daemons(tmp_path: Path, scene: BundledScene) -> None:
    a = start_daemon(tmp_path / "a", "pair")
    b = start_daemon(tmp_path / "b", "pair", connect=[a.endpoint])
    try:
        with PlannerClient(namespace="pair", connect=[a.endpoint, b.endpoint]) as c:
            ids = {s.daemon_id for s in c.status()}
            assert len(ids) == 2
            c.update_scene("shared", place_cloud=scene.place, table=scene.table)
            for s in c.status():  # every daemon holds its own copy
                assert [x.scene_id for x in s.scenes] == ["shared"], s.daemon_id
            plans = [c.plan(scene.object, scene.task, scene_id="shared", plan_motion=False) for _ in range(2)]
            assert all(p.status == "success" for p in plans) and plans[0] == plans[1]
            # One daemon leaves; the other still answers.
            b.stop()
            assert c.plan(scene.object, scene.task, scene_id="shared", plan_motion=False) == plans[0]
    finally:
        b.stop()
        a.stop()


def test_a_daemon_whose_port_was_taken_starts_again_on_another(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # The race start_daemon guards against, made certain: its first pick is
    # a loopback port another process is already listening on.
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as blocker:
        blocker.bind(("127.0.0.1", 0))
        blocker.listen()
        taken = [blocker.getsockname()[1]]
        real = conftest.free_port
        monkeypatch.setattr(conftest, "free_port", lambda: taken.pop() if taken else real())
        d = start_daemon(tmp_path, "taken")
        try:
            assert d.endpoint != f"tcp/127.0.0.1:{blocker.getsockname()[1]}"
            assert "Address already in use" in (tmp_path / "serve-taken-0.stderr").read_text()
            with PlannerClient(namespace="taken", connect=[d.endpoint]) as c:
                assert len(c.status()) == 1
        finally:
            d.stop()
