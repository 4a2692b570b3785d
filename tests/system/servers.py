"""Real servers for the tests: a two-node Ray cluster and an MLflow tracking server, both
on loopback, started as this test's own processes and stopped by their ids; and what a
process tree is listening on, read from /proc (no ss or psutil needed)."""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import pytest

BIN = Path(sys.executable).parent
# Ray treats the literal 127.0.0.1 as "this machine" and swaps in the external IP when a
# node joins a cluster, so the two nodes use other loopback addresses.
HEAD_IP, WORKER_IP = "127.0.0.2", "127.0.0.3"


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket() as probe:
        probe.bind((host, 0))
        return int(probe.getsockname()[1])


def clean_env(**extra: str) -> dict[str, str]:
    """This environment without MLflow and Ray settings of the user's, plus ``extra``."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("MLFLOW_", "RAY_"))}
    env.update(extra)
    return env


def run_designrl(
    cwd: Path, *args: str, env: dict[str, str] | None = None, timeout: float = 900
) -> subprocess.CompletedProcess[str]:
    """``designrl ARGS`` as a subprocess in ``cwd``, by default without the user's MLflow
    and Ray settings."""
    return subprocess.run(
        [sys.executable, "-m", "designrl", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        env=clean_env() if env is None else env,
        timeout=timeout,
    )


@dataclass
class Explorer:
    """A running ``designrl explore``: its URL and process (its own process group)."""

    url: str
    process: subprocess.Popen[str]
    errors: IO[str]  # its stderr, in a temporary file so a full pipe can never block it

    def stderr(self) -> str:
        self.errors.seek(0)
        return self.errors.read()

    def stop(self, timeout: float = 30) -> int:
        """Ctrl-C, as a user stops it; returns the exit code."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
        try:
            return self.process.wait(timeout=timeout)
        finally:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.process.pid, signal.SIGKILL)


@contextlib.contextmanager
def explorer(cwd: Path, *args: str, timeout: float = 120) -> Iterator[Explorer]:
    """``designrl explore explore.port=0 ARGS`` in ``cwd``, stopped (and its whole process
    group gone) afterwards."""
    from designrl.apps.explorer.process import start_explorer

    with tempfile.TemporaryFile("w+") as errors:
        process, url = start_explorer(list(args), cwd, clean_env(), errors, timeout)
        app = Explorer(url or "", process, errors)
        try:
            if url is None:
                raise RuntimeError(f"explorer did not start: {app.stderr()[-2000:]}")
            yield app
        finally:
            app.stop()


def call(
    app: Explorer,
    path: str,
    body: Any = None,
    raw: bytes | None = None,
    headers: dict[str, str] | None = None,
) -> tuple[int, Any]:
    """POST (with a body) or GET ``path``, as the page sends it (JSON, or for raw bodies the
    upload header); returns the status and the decoded JSON."""
    data = raw if raw is not None else (None if body is None else json.dumps(body).encode())
    request = urllib.request.Request(app.url + path.lstrip("/"), data=data)
    if body is not None:
        request.add_header("Content-Type", "application/json")
    elif raw is not None:
        request.add_header("X-Designrl", "1")
    for key, value in (headers or {}).items():
        request.add_header(key, value)
    try:
        with urllib.request.urlopen(request, timeout=60) as response:
            return response.status, json.loads(response.read())
    except urllib.error.HTTPError as error:
        return error.code, json.loads(error.read())


def select(app: Explorer, height: float, release: bool = True, **extra: Any) -> dict[str, Any]:
    status, view = call(
        app,
        "api/select",
        {"height": height, "density": 2.0, "seed": 0, "release": release, **extra},
    )
    assert status == 200, view
    return view


def events(app: Explorer, within_s: float = 90) -> Iterator[dict[str, Any]]:
    """The live view's server-sent events, decoded; the test fails if the loop reading them
    has not stopped within ``within_s`` (keepalives would otherwise keep it waiting)."""
    deadline = time.monotonic() + within_s
    with urllib.request.urlopen(app.url + "api/live", timeout=within_s) as stream:
        for line in stream:
            if time.monotonic() > deadline:
                pytest.fail(f"the event the test waits for did not come within {within_s} s")
            if line.startswith(b"data: "):
                yield json.loads(line[6:])


def _wait_for(check, timeout: float, what: str) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if check():
            return
        time.sleep(0.5)
    raise TimeoutError(f"{what} did not come up within {timeout:.0f} s")


def _stop(process: subprocess.Popen[bytes], timeout: float = 60) -> None:
    """SIGTERM the process group this test started, then SIGKILL what is left of it."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGTERM)
    try:
        process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        process.wait(timeout=10)


def process_tree(root: int) -> set[int]:
    """``root`` and all its descendants (by parent id), also those in other sessions."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), []).append(int(entry.name))
    tree, todo = set(), [root]
    while todo:
        pid = todo.pop()
        if pid not in tree:
            tree.add(pid)
            todo.extend(children.get(pid, []))
    return tree


def _decode(address: str) -> tuple[str, int]:
    host, port = address.split(":")
    raw = bytes.fromhex(host)
    if len(raw) == 4:
        return socket.inet_ntop(socket.AF_INET, raw[::-1]), int(port, 16)
    words = b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4))
    return socket.inet_ntop(socket.AF_INET6, words), int(port, 16)


def listening_addresses(pids: set[int]) -> set[tuple[str, int]]:
    """The TCP (host, port) pairs that any of ``pids`` listens on."""
    inodes: set[str] = set()
    for pid in pids:
        with contextlib.suppress(OSError):
            for fd in Path(f"/proc/{pid}/fd").iterdir():
                with contextlib.suppress(OSError):
                    target = os.readlink(fd)
                    if target.startswith("socket:["):
                        inodes.add(target[8:-1])
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with contextlib.suppress(OSError):
            for line in Path(table).read_text().splitlines()[1:]:
                fields = line.split()
                if fields[3] == "0A" and fields[9] in inodes:  # 0A: LISTEN
                    found.add(_decode(fields[1]))
    return found


def is_loopback(host: str) -> bool:
    return (
        host.startswith("127.")
        or host in ("::1", "::ffff:127.0.0.1")
        or (host.startswith("::ffff:127."))
    )


@dataclass
class RayCluster:
    address: str
    token: str
    head: subprocess.Popen[bytes]
    worker: subprocess.Popen[bytes]
    temp_dir: Path

    def env(self) -> dict[str, str]:
        """What a driver needs to join: the cluster's auth token."""
        return clean_env(RAY_AUTH_MODE="token", RAY_AUTH_TOKEN=self.token)

    def stop_worker(self) -> None:
        """Take the worker node away (its `ray start --block` stops its raylet)."""
        _stop(self.worker)


@contextlib.contextmanager
def ray_cluster(
    head_cpus: int = 1, worker_cpus: int = 1, worker_resources: str = '{"second_node": 1}'
) -> Iterator[RayCluster]:
    """``ray start --head`` and a second ``ray start --address=...`` with its own resources,
    with token authentication (Ray's default for ``ray start``) under a fresh random token."""
    port = free_port(HEAD_IP)
    token = secrets.token_hex(32)
    # Short: Ray's unix socket paths under it must stay below 108 characters.
    temp_dir = Path(tempfile.mkdtemp(prefix="drl", dir="/tmp"))
    env = clean_env(RAY_AUTH_MODE="token", RAY_AUTH_TOKEN=token)
    logs = temp_dir / "logs"
    logs.mkdir()
    common = ["--block", "--disable-usage-stats"]
    head = subprocess.Popen(
        [str(BIN / "ray"), "start", "--head", f"--port={port}", f"--node-ip-address={HEAD_IP}",
         f"--num-cpus={head_cpus}", "--include-dashboard=false",
         f"--temp-dir={temp_dir / 'ray'}", *common],
        env=env, stdout=(logs / "head.log").open("wb"), stderr=subprocess.STDOUT,
        start_new_session=True,
    )  # fmt: skip
    worker: subprocess.Popen[bytes] | None = None
    try:
        _wait_for(lambda: b"--block" in (logs / "head.log").read_bytes(), 90, "the Ray head")
        worker = subprocess.Popen(
            [str(BIN / "ray"), "start", f"--address={HEAD_IP}:{port}",
             f"--node-ip-address={WORKER_IP}", f"--num-cpus={worker_cpus}",
             f"--resources={worker_resources}", *common],
            env=env, stdout=(logs / "worker.log").open("wb"), stderr=subprocess.STDOUT,
            start_new_session=True,
        )  # fmt: skip
        _wait_for(lambda: b"--block" in (logs / "worker.log").read_bytes(), 90, "the Ray worker")
        yield RayCluster(f"{HEAD_IP}:{port}", token, head, worker, temp_dir)
    finally:
        if worker is not None:
            _stop(worker)
        _stop(head)
        shutil.rmtree(temp_dir, ignore_errors=True)


@dataclass
class MlflowServer:
    uri: str
    process: subprocess.Popen[bytes]
    folder: Path


def start_mlflow(folder: Path, port: int) -> subprocess.Popen[bytes]:
    """``mlflow server`` on 127.0.0.1:port with a SQLite store and an artifact folder in
    ``folder``; returns once it answers /health."""
    folder.mkdir(parents=True, exist_ok=True)
    process = subprocess.Popen(
        [str(BIN / "mlflow"), "server", "--host", "127.0.0.1", "--port", str(port),
         "--backend-store-uri", f"sqlite:///{folder / 'mlflow.db'}",
         "--artifacts-destination", str(folder / "artifacts"), "--workers", "1"],
        env=clean_env(), stdout=(folder / "server.log").open("ab"), stderr=subprocess.STDOUT,
        start_new_session=True,
    )  # fmt: skip
    uri = f"http://127.0.0.1:{port}"

    def healthy() -> bool:
        if process.poll() is not None:
            raise RuntimeError(f"mlflow server exited: {(folder / 'server.log').read_text()}")
        try:
            with urllib.request.urlopen(f"{uri}/health", timeout=2) as response:
                return bool(response.status == 200)
        except OSError:
            return False

    try:
        _wait_for(healthy, 120, "the MLflow server")
    except BaseException:
        _stop(process)
        raise
    return process


def stop_mlflow(process: subprocess.Popen[bytes]) -> None:
    _stop(process)


@contextlib.contextmanager
def mlflow_server(folder: Path) -> Iterator[MlflowServer]:
    """``mlflow server`` on 127.0.0.1 with a SQLite store and an artifact folder."""
    port = free_port()
    process = start_mlflow(folder, port)
    try:
        yield MlflowServer(f"http://127.0.0.1:{port}", process, folder)
    finally:
        _stop(process)
