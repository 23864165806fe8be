"""Shared fixtures: the bundled scene, one planner, and a daemon on loopback."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import jpp

REPO = Path(__file__).resolve().parents[3]
SCENE = REPO / "assets" / "scenes" / "pick_place"


def jpp_bin() -> Path:
    """The `jpp` binary: $JPP_BIN, else the workspace's debug build (built if missing)."""
    if "JPP_BIN" in os.environ:
        return Path(os.environ["JPP_BIN"]).resolve()
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    path = target / "debug" / "jpp"
    if not path.exists():
        subprocess.run(["cargo", "build", "-q", "-p", "jpp-server", "--bin", "jpp"], cwd=REPO, check=True)
    return path


class BundledScene:
    """assets/scenes/pick_place: clouds, table and task of `jpp demo`."""

    def __init__(self) -> None:
        self.object = jpp.read_cloud(SCENE / "object.ply")
        self.place = jpp.read_cloud(SCENE / "place.ply")
        self.grasp = jpp.read_cloud(SCENE / "grasp.ply")
        meta = json.loads((SCENE / "planning.json").read_text())
        self.table_values = [float(v) for v in meta["table"]]
        t = self.table_values
        self.table = jpp.Table((t[0], t[1]), (t[2], t[3]), t[4])
        kind, args = meta["task"].split(":")
        assert kind == "target"
        x, y, z, yaw = (float(v) for v in args.split(","))
        self.target = np.array([x, y, z])
        self.task = jpp.TargetPose(self.target, yaw)
        self.task_arg = meta["task"]


@pytest.fixture(scope="session")
def scene() -> BundledScene:
    return BundledScene()


@pytest.fixture(scope="session")
def planner() -> jpp.Planner:
    return jpp.Planner()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Daemon:
    def __init__(self, proc: subprocess.Popen[bytes], endpoint: str, namespace: str, log_dir: Path) -> None:
        self.proc = proc
        self.endpoint = endpoint
        self.namespace = namespace
        self.log_dir = log_dir

    def stop(self) -> None:
        """SIGTERM, as a supervisor would; the daemon finishes what it runs."""
        self.proc.terminate()
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()


def start_daemon(log_dir: Path, namespace: str, connect: list[str] | None = None) -> Daemon:
    """`jpp serve` on a free loopback port (multicast scouting is off by default), answering.

    The port is picked before the daemon binds it, so another process may
    take it in between: a daemon that exits saying so is started again on
    a new port (up to 4 tries). Its stderr goes to a file in `log_dir`.
    """
    from jpp.client import PlannerClient

    log_dir.mkdir(parents=True, exist_ok=True)
    for attempt in range(4):
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        cmd = [str(jpp_bin()), "serve", "--listen", endpoint, "--namespace", namespace, "--log-dir", str(log_dir)]
        for peer in connect or []:
            cmd += ["--connect", peer]
        err_path = log_dir / f"serve-{namespace}-{attempt}.stderr"
        with open(err_path, "wb") as err:
            proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=err)
        d = Daemon(proc, endpoint, namespace, log_dir)
        try:
            with PlannerClient(namespace=namespace, connect=[endpoint], status_timeout=0.5) as c:
                deadline = time.monotonic() + 60
                while not c.statuses():
                    if proc.poll() is not None:
                        break
                    if time.monotonic() > deadline:
                        raise RuntimeError("jpp serve did not answer within 60 s")
                    time.sleep(0.1)
        except BaseException:
            d.stop()
            raise
        if proc.poll() is None:
            return d
        text = err_path.read_text(errors="replace")
        if "Address already in use" not in text:
            raise RuntimeError(f"jpp serve exited with {proc.returncode}: {text[-2000:]}")
    raise RuntimeError("jpp serve found no free loopback port in 4 tries")


@pytest.fixture(scope="module")
def daemon(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Daemon]:
    d = start_daemon(tmp_path_factory.mktemp("logs"), "pytest")
    yield d
    d.stop()
