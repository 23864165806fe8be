"""A client of the jpp planning daemon (``jpp serve``) over Zenoh.

The daemon answers queries on these keys (``<ns>`` is its namespace)::

    jpp/<ns>/status                 ServiceStatus of every daemon (queried with target ALL)
    jpp/<ns>/daemon/<id>/plan       PlanRequest -> PlanResponse, one daemon by its id
    jpp/<ns>/scene/update           SceneUpdate -> SceneUpdateResponse, sent to every daemon

:meth:`PlannerClient.plan` asks every daemon for its status, sends the
request to the least loaded, moves on to the next when one answers busy or
shutting down, and retries for ``retry_for`` seconds when none answers;
scene updates go to every daemon, since each holds its own copy. Plans come
back as the same :class:`jpp.Plan` the in-process planner returns.

By default the client is a Zenoh peer that connects to the daemon's default
endpoint ``tcp/127.0.0.1:7447``, listens nowhere and does no multicast
scouting; pass ``connect=[...]`` or a full ``zenoh.Config`` for other setups.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
import zenoh
from google.protobuf.message import DecodeError

from . import proto
from ._jpp import Inline, InvalidInputError, JppError, Pack, Plan, Stack, Table, TargetPose

__all__ = [
    "DaemonBusyError",
    "DaemonError",
    "InvalidRequestError",
    "NoDaemonError",
    "PlannerClient",
    "cloud_message",
    "pose_message",
]

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
_PLANNERS = {"joint": 1, "sequential": 2, "sampling": 3}


class DaemonError(JppError):
    """A daemon answered with an error; ``code`` is its ``jpp.v1.Code`` name."""

    def __init__(self, code: str, message: str, daemon_id: str = "") -> None:
        super().__init__(f"{code}: {message}" + (f" (daemon {daemon_id})" if daemon_id else ""))
        self.code = code
        self.message = message
        self.daemon_id = daemon_id


class NoDaemonError(DaemonError):
    """No daemon answered in time: is ``jpp serve`` running on this Zenoh network and namespace?"""


class DaemonBusyError(DaemonError):
    """Every daemon that answered had its queue full (``CODE_RESOURCE_EXHAUSTED``)."""


class InvalidRequestError(DaemonError, InvalidInputError):
    """The daemon rejected the request's content (``CODE_INVALID_ARGUMENT``)."""


def _raise_for(status: Any, daemon_id: str) -> None:
    if status is None or status.code == proto.Code.Value("CODE_OK"):
        return
    code = proto.Code.Name(status.code) if status.code in proto.Code.values() else str(status.code)
    cls: type[DaemonError] = {
        "CODE_INVALID_ARGUMENT": InvalidRequestError,
        "CODE_RESOURCE_EXHAUSTED": DaemonBusyError,
    }.get(code, DaemonError)
    raise cls(code, status.message, daemon_id)


def _plan_wait(timeout: float, deadline_s: float, default_s: float) -> float:
    """How long to wait for one daemon's answer to a plan before taking its
    silence for absence: ``timeout``, or the plan's deadline (the request's,
    or the daemon's default for one that sets none) and 5 s if longer. A
    deadline the daemon refuses at once (negative, not finite) waits
    ``timeout``; Zenoh takes no timeout past 1e9 s."""
    d = default_s if deadline_s == 0 else deadline_s
    if not (math.isfinite(d) and d >= 0):
        return timeout
    return max(timeout, min(d, 1e9) + 5.0)


def _update_reply(codes: Sequence[int], reading: bool = False) -> int:
    """Which of the daemons' answers to a scene update counts: the first
    error, else the first answer; for an update without ops (``reading`` a
    scene's info), the first that found the scene, if one did (a daemon
    started after the scene was sent holds none). A daemon shutting down
    (UNAVAILABLE) is passed over where another one answered: the update is
    theirs to apply."""
    ok, leaving = proto.Code.Value("CODE_OK"), proto.Code.Value("CODE_UNAVAILABLE")
    found = [i for i, c in enumerate(codes) if c == ok] if reading else []
    errors = [i for i, c in enumerate(codes) if c not in (ok, leaving)]
    staying = [i for i, c in enumerate(codes) if c != leaving]
    return (found or errors or staying or [0])[0]


def _points(points: npt.ArrayLike, what: str) -> np.ndarray:
    a = np.asarray(points, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        raise InvalidInputError(f"{what} must have shape (N, 3), got {a.shape}")
    return a


def cloud_message(
    points: npt.ArrayLike,
    camera: Sequence[float] | None = None,
    what: str = "cloud",
    labels: npt.ArrayLike | None = None,
) -> Any:
    """A ``jpp.v1.PointCloud`` of (N, 3) world points (sent as float32), with
    an instance label per point (whole numbers, sent as uint32) if given."""
    a = _points(points, what)
    msg = proto.PointCloud(frame_id="world", timestamp_ns=time.time_ns(), data=a.astype("<f4").tobytes())
    if labels is not None:
        try:
            lab = np.asarray(labels, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise InvalidInputError(f"{what} labels must be numbers: {e}") from e
        if lab.shape != (len(a),):
            raise InvalidInputError(f"{what} labels must have shape ({len(a)},), one per point, got {lab.shape}")
        if not np.all((lab == np.floor(lab)) & (lab >= 0) & (lab < 2**32)):
            raise InvalidInputError(f"{what} labels must be whole numbers from 0 to 2**32 - 1")
        msg.labels = lab.astype("<u4").tobytes()
    if camera is not None:
        x, y, z = (float(v) for v in camera)
        msg.camera_origin.CopyFrom(proto.Vec3(x=x, y=y, z=z))
    return msg


def pose_message(pose: npt.ArrayLike) -> Any:
    """A ``jpp.v1.Pose`` of a 4x4 rigid transform."""
    t = np.asarray(pose, dtype=np.float64)
    if t.shape != (4, 4) or not np.all(np.isfinite(t)):
        raise InvalidInputError(f"pose must be a finite 4x4 matrix, got shape {t.shape}")
    r = t[:3, :3]
    # The same test as the in-process bindings' (jpp.Planner, jpp.Scene).
    if np.abs(r.T @ r - np.eye(3)).max() > 1e-6 or np.linalg.det(r) < 0 or not np.array_equal(t[3], [0, 0, 0, 1]):
        raise InvalidInputError(f"pose is not a rigid transform (last row {t[3].tolist()})")
    # Shepperd's method: the largest of w, x, y, z first, for accuracy.
    w2, x2, y2, z2 = (
        1 + r[0, 0] + r[1, 1] + r[2, 2],
        1 + r[0, 0] - r[1, 1] - r[2, 2],
        1 - r[0, 0] + r[1, 1] - r[2, 2],
        1 - r[0, 0] - r[1, 1] + r[2, 2],
    )
    k = int(np.argmax([w2, x2, y2, z2]))
    if k == 0:
        s = 2 * np.sqrt(w2)
        q = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, s / 4]
    elif k == 1:
        s = 2 * np.sqrt(x2)
        q = [s / 4, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s]
    elif k == 2:
        s = 2 * np.sqrt(y2)
        q = [(r[0, 1] + r[1, 0]) / s, s / 4, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s]
    else:
        s = 2 * np.sqrt(z2)
        q = [(r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, s / 4, (r[1, 0] - r[0, 1]) / s]
    return proto.Pose(
        position=proto.Vec3(x=t[0, 3], y=t[1, 3], z=t[2, 3]),
        orientation=proto.Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]),
    )


def _table_message(table: Table | Sequence[float]) -> Any:
    if not isinstance(table, Table) and len(table) != 5:
        raise InvalidInputError(f"table must be a jpp.Table or (min_x, min_y, max_x, max_y, z), got {len(table)} numbers")
    t = table if isinstance(table, Table) else Table(tuple(table[:2]), tuple(table[2:4]), table[4])
    return proto.Table(min_x=t.min[0], min_y=t.min[1], max_x=t.max[0], max_y=t.max[1], z=t.z)


def _task_message(task: Any) -> Any:
    msg = proto.Task()
    if isinstance(task, TargetPose):
        x, y, z = task.position
        msg.target.position.CopyFrom(proto.Vec3(x=x, y=y, z=z))
        msg.target.yaw = task.yaw
        msg.target.yaw_weight = task.yaw_weight
    elif isinstance(task, Pack):
        msg.pack.SetInParent()
    elif isinstance(task, Stack):
        msg.stack.x, msg.stack.y = task.xy
    elif isinstance(task, Inline):
        msg.inline.x, msg.inline.y = task.point
        msg.inline.angle = task.angle
    else:
        raise InvalidInputError(
            f"the daemon plans TargetPose, Pack, Stack or Inline tasks, got {type(task).__name__} "
            "(a CustomCost runs in-process only: use jpp.Planner)"
        )
    return msg


def _zenoh_config(connect: Sequence[str] | None, mode: str) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("connect/endpoints", json.dumps(list(connect or [DEFAULT_ENDPOINT])))
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


class PlannerClient:
    """Plans through the daemons of one namespace.

    ``config`` is a ``zenoh.Config``, a Zenoh config file, or ``None`` for a
    peer connecting to ``connect`` (default ``["tcp/127.0.0.1:7447"]``, the
    daemon's default) with multicast scouting off. ``timeout`` bounds the
    wait for one plan (seconds), ``status_timeout`` the status query, and
    ``retry_for`` how long to keep asking when no daemon answers.
    """

    def __init__(
        self,
        config: zenoh.Config | str | os.PathLike[str] | None = None,
        namespace: str = "default",
        *,
        connect: Sequence[str] | None = None,
        mode: str = "peer",
        timeout: float = 60.0,
        status_timeout: float = 2.0,
        retry_for: float = 5.0,
    ) -> None:
        if not namespace or any(c in namespace for c in "/*$?#"):
            raise InvalidInputError(f"namespace must be one non-empty key chunk, got {namespace!r}")
        try:
            if isinstance(config, zenoh.Config):
                conf = config
            elif config is not None:
                conf = zenoh.Config.from_file(os.fspath(config))
            else:
                conf = _zenoh_config(connect, mode)
            self._session = zenoh.open(conf)
        except zenoh.ZError as e:
            raise DaemonError("ZENOH_ERROR", f"cannot open a Zenoh session: {e}") from e
        self.namespace = namespace
        #: The endpoints it was asked to connect to (empty with a config).
        self.endpoints = list(connect or [DEFAULT_ENDPOINT]) if config is None else []
        self.timeout = timeout
        self.status_timeout = status_timeout
        self.retry_for = retry_for
        self._prefix = f"jpp/{namespace}"

    # -- plumbing ---------------------------------------------------------

    def _query(self, key: str, payload: bytes, *, all_: bool, timeout: float) -> list[bytes]:
        """The replies to one query. Every daemon answers on the key asked,
        so consolidation must be off: Zenoh's default keeps one reply per key."""
        target = zenoh.QueryTarget.ALL if all_ else zenoh.QueryTarget.BEST_MATCHING
        out: list[bytes] = []
        error = None
        try:
            replies = self._session.get(
                key, payload=payload, target=target, consolidation=zenoh.ConsolidationMode.NONE, timeout=timeout
            )
            for reply in replies:
                if reply.ok is not None:
                    out.append(reply.ok.payload.to_bytes())
                    if not all_:
                        break
                elif reply.err is not None:
                    error = reply.err.payload.to_string()
        except zenoh.ZError as e:
            raise DaemonError("ZENOH_ERROR", f"{key}: {e}") from e
        if not out and error is not None and error != "Timeout":
            raise DaemonError("ZENOH_ERROR", f"{key}: {error}")
        return out

    def _no_daemon(self, key: str, waited: float) -> NoDaemonError:
        return NoDaemonError(
            "NO_DAEMON",
            f"no jpp daemon answered on '{key}' within {waited:g} s: "
            f"is `jpp serve` running in namespace '{self.namespace}' on this Zenoh network?",
        )

    @staticmethod
    def _decode(cls: Any, data: bytes, key: str) -> Any:
        try:
            return cls.FromString(data)
        except DecodeError as e:
            raise DaemonError("MALFORMED_REPLY", f"{key}: not a {cls.DESCRIPTOR.full_name}: {e}") from e

    # -- API --------------------------------------------------------------

    def statuses(self) -> list[Any]:
        """``jpp.v1.ServiceStatus`` of every daemon that answers (possibly none)."""
        key = f"{self._prefix}/status"
        replies = self._query(key, proto.StatusRequest().SerializeToString(), all_=True, timeout=self.status_timeout)
        return [self._decode(proto.ServiceStatus, b, key) for b in replies]

    def status(self) -> list[Any]:
        """Like :meth:`statuses`, but raises :class:`NoDaemonError` when none answers."""
        found = self.statuses()
        if not found:
            raise self._no_daemon(f"{self._prefix}/status", self.status_timeout)
        return found

    def plan_request(self, request: Any) -> Any:
        """Sends a ``jpp.v1.PlanRequest``; returns the ``PlanResponse`` (any code).

        Each daemon gets ``timeout`` seconds to answer, or the plan's
        deadline (the request's, else the daemon's default) and 5 s more if
        that is longer."""
        payload = request.SerializeToString()
        wait = self.timeout
        start = time.monotonic()
        silent: list[str] = []
        while True:
            daemons = sorted(
                (s for s in self.statuses() if not s.shutting_down),
                key=lambda s: (s.queued + s.busy_workers, s.daemon_id),
            )
            # A plan in a stored scene: only the daemons that hold it, where
            # any does (one started after the scene was sent holds none).
            if request.WhichOneof("scene") == "scene_id":
                holding = [s for s in daemons if any(i.scene_id == request.scene_id for i in s.scenes)]
                daemons = holding or daemons
            busy = None
            for s in daemons:
                key = f"{self._prefix}/daemon/{s.daemon_id}/plan"
                wait = _plan_wait(self.timeout, request.deadline_s, s.default_deadline_s)
                replies = self._query(key, payload, all_=False, timeout=wait)
                if not replies:
                    silent.append(s.daemon_id)  # left, or planning past `wait`: try the next
                    continue
                resp = self._decode(proto.PlanResponse, replies[0], key)
                code = proto.Code.Name(resp.status.code) if resp.status.code in proto.Code.values() else ""
                if code == "CODE_RESOURCE_EXHAUSTED":
                    busy = resp
                elif code != "CODE_UNAVAILABLE":
                    return resp
            if busy is not None:
                return busy
            if time.monotonic() - start > self.retry_for:
                if silent:
                    raise NoDaemonError(
                        "NO_DAEMON",
                        f"daemon(s) {', '.join(sorted(set(silent)))} answered the status query but not the "
                        f"plan within {wait:g} s (raise PlannerClient.timeout for longer plans)",
                    )
                raise self._no_daemon(f"{self._prefix}/status", self.retry_for)
            time.sleep(0.05)

    def plan(
        self,
        object_cloud: npt.ArrayLike,
        task: TargetPose | Pack | Stack | Inline,
        *,
        scene_id: str | None = None,
        place_cloud: npt.ArrayLike | None = None,
        grasp_cloud: npt.ArrayLike | None = None,
        table: Table | Sequence[float] | None = None,
        camera: Sequence[float] | None = None,
        place_labels: npt.ArrayLike | None = None,
        planner: str = "joint",
        deadline: float | None = None,
        seed: int = 0,
        start: npt.ArrayLike | None = None,
        plan_motion: bool = True,
        request_id: str = "",
    ) -> Plan:
        """Plans on a daemon, in a scene it holds (``scene_id``) or one sent
        with the request (``place_cloud``, ``table``, optional ``grasp_cloud``
        and ``place_labels``, an instance label per place point).
        ``deadline`` is in seconds from the request's arrival; ``None`` or 0
        leaves the daemon's default (its ``default_deadline_s``).
        Returns the :class:`jpp.Plan`; an error answer raises a :class:`DaemonError`."""
        if planner not in _PLANNERS:
            raise InvalidInputError(f"unknown planner '{planner}': expected joint, sequential or sampling")
        if not 0 <= seed < 2**64:
            raise InvalidInputError(f"seed must be in [0, 2**64), got {seed}")
        if deadline is not None and not (math.isfinite(deadline) and deadline >= 0):
            raise InvalidInputError(f"deadline must be ≥ 0 seconds (0: the daemon's default), got {deadline}")
        req = proto.PlanRequest(request_id=request_id, planner=_PLANNERS[planner], seed=seed)
        req.object.CopyFrom(cloud_message(object_cloud, camera, "object_cloud"))
        req.task.CopyFrom(_task_message(task))
        if scene_id is not None:
            if place_cloud is not None or grasp_cloud is not None or table is not None or place_labels is not None:
                raise InvalidInputError("give scene_id or the inline scene (place_cloud, table), not both")
            req.scene_id = scene_id
        else:
            if place_cloud is None or table is None:
                raise InvalidInputError("without scene_id the request needs place_cloud and table")
            req.inline_scene.place.CopyFrom(cloud_message(place_cloud, camera, "place_cloud", place_labels))
            req.inline_scene.table.CopyFrom(_table_message(table))
            if grasp_cloud is not None:
                req.inline_scene.grasp.CopyFrom(cloud_message(grasp_cloud, camera, "grasp_cloud"))
        if deadline is not None:
            req.deadline_s = deadline
        if start is not None:
            req.start.extend(np.asarray(start, dtype=np.float64).ravel().tolist())
        req.skip_motion = not plan_motion
        resp = self.plan_request(req)
        _raise_for(resp.status, resp.daemon_id)
        if not resp.HasField("plan"):
            raise DaemonError("MALFORMED_REPLY", "an OK reply without a plan", resp.daemon_id)
        return Plan.from_protobuf(resp.plan.SerializeToString())

    def update_scene(
        self,
        scene_id: str,
        *,
        place_cloud: npt.ArrayLike | None = None,
        grasp_cloud: npt.ArrayLike | None = None,
        table: Table | Sequence[float] | None = None,
        camera: Sequence[float] | None = None,
        place_labels: npt.ArrayLike | None = None,
        placed: tuple[npt.ArrayLike, npt.ArrayLike] | None = None,
        picked: tuple[npt.ArrayLike, float] | None = None,
        delete: bool = False,
    ) -> Any:
        """Changes scene ``scene_id`` on every daemon (creating it): new place or
        grasp clouds (``place_labels``: an instance label per place point),
        the table, an executed placement ``placed=(object_cloud,
        place_transform)`` (its SDF is updated, not rebuilt), an executed pick
        ``picked=(object_cloud, radius)``, or ``delete``. The operations apply
        in that order, all or none, on each daemon; across daemons the update
        is not atomic: where one refuses what another applied, the refusal is
        raised, and the scenes differ until it is sent again (a ``placed``
        sent twice is two placements). With no operation it reads the
        scene's info (a ``DaemonError`` with code ``CODE_NOT_FOUND`` if there
        is none). Returns the ``jpp.v1.SceneInfo``."""
        msg = proto.SceneUpdate(scene_id=scene_id)
        if place_labels is not None and place_cloud is None:
            raise InvalidInputError("place_labels without place_cloud")
        clouds = (("CLOUD_ROLE_PLACE", place_cloud, place_labels), ("CLOUD_ROLE_GRASP", grasp_cloud, None))
        for role, cloud, labels in clouds:
            if cloud is not None:
                op = msg.ops.add()
                op.set_cloud.role = proto.enums["CloudRole"].Value(role)
                what = role.split("_")[-1].lower() + "_cloud"
                op.set_cloud.cloud.CopyFrom(cloud_message(cloud, camera, what, labels))
        if table is not None:
            msg.ops.add().set_table.CopyFrom(_table_message(table))
        if placed is not None:
            op = msg.ops.add()
            op.placed.object.CopyFrom(cloud_message(placed[0], None, "placed object"))
            op.placed.place_transform.CopyFrom(pose_message(placed[1]))
        if picked is not None:
            op = msg.ops.add()
            op.picked.object.CopyFrom(cloud_message(picked[0], None, "picked object"))
            op.picked.radius = float(picked[1])
        if delete:
            msg.ops.add().delete = True
        key = f"{self._prefix}/scene/update"
        # Every daemon answers at once; a short wait bounds the cost of one that just left.
        replies = self._query(key, msg.SerializeToString(), all_=True, timeout=5 * self.status_timeout)
        if not replies:
            raise self._no_daemon(key, 5 * self.status_timeout)
        answers = [self._decode(proto.SceneUpdateResponse, b, key) for b in replies]
        a = answers[_update_reply([a.status.code for a in answers], reading=not msg.ops)]
        _raise_for(a.status, a.daemon_id)
        return a.scene

    def stream_cloud(
        self,
        scene_id: str,
        role: str,
        points: npt.ArrayLike,
        camera: Sequence[float] | None = None,
        labels: npt.ArrayLike | None = None,
    ) -> None:
        """Publishes a cloud for scene ``scene_id`` (``role``: ``"place"`` or
        ``"grasp"``; a place cloud may carry an instance label per point) on
        ``jpp/<ns>/scene/<id>/cloud/<role>``, as a camera node
        would: every daemon replaces that cloud of the scene (creating it).
        Fire and forget: nothing answers; see :meth:`statuses` for the result."""
        if role not in ("place", "grasp"):
            raise InvalidInputError(f"role must be 'place' or 'grasp', got {role!r}")
        if labels is not None and role != "place":
            raise InvalidInputError("only a place cloud takes labels")
        if not scene_id or any(c in scene_id for c in "/*$?#"):
            raise InvalidInputError(f"scene_id must be one non-empty key chunk, got {scene_id!r}")
        msg = cloud_message(points, camera, f"{role} cloud", labels)
        try:
            self._session.put(f"{self._prefix}/scene/{scene_id}/cloud/{role}", msg.SerializeToString())
        except zenoh.ZError as e:
            raise DaemonError("ZENOH_ERROR", f"cannot publish the cloud: {e}") from e

    def close(self) -> None:
        """Closes the Zenoh session."""
        if not self._session.is_closed():
            self._session.close()  # type: ignore[no-untyped-call]

    def __enter__(self) -> PlannerClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
