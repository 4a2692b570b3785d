"""The explorer's app end to end over HTTP: a real ``designrl explore`` process (uvicorn, the
reference network, a spawned PyBullet worker), its JSON API, its event stream of rendered
frames, bad input of every kind, a killed simulator, Ctrl-C, and the desktop mode's
display check (and, under Xvfb, its window)."""

from __future__ import annotations

import base64
import io
import json
import os
import re
import shutil
import signal
import socket
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from tests.system.servers import (
    Explorer,
    call,
    clean_env,
    events,
    explorer,
    is_loopback,
    listening_addresses,
    process_tree,
    run_designrl,
    select,
)

pytestmark = pytest.mark.slow
REQUIRE_SYSTEM_TOOLS = os.environ.get("DESIGNRL_REQUIRE_SYSTEM_TOOLS") == "1"


def wait_for_health(app: Explorer, key: str, above: int, timeout_s: float) -> dict[str, Any]:
    """``/api/health`` once its counter ``key`` has passed ``above`` (or at the timeout)."""
    deadline = time.monotonic() + timeout_s
    while True:
        _, health = call(app, "api/health")
        if health[key] > above or time.monotonic() > deadline:
            return dict(health)
        time.sleep(0.1)


@pytest.fixture(scope="module")
def app(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Explorer]:
    folder = tmp_path_factory.mktemp("explore")
    with explorer(folder, "explore.max_upload_mb=0.5", "explore.speed=2") as running:
        yield running


def test_the_app_serves_the_page_on_loopback_only(app: Explorer) -> None:
    with urllib.request.urlopen(app.url, timeout=30) as response:
        page = response.read().decode()
    assert "designrl explorer" in page and "/static/explorer.js" in page
    with urllib.request.urlopen(app.url + "static/explorer.js", timeout=30) as response:
        assert b"explorerStats" in response.read()
    addresses = listening_addresses(process_tree(app.process.pid))
    assert addresses, "the app listens on nothing"
    assert all(is_loopback(host) for host, _ in addresses), addresses


def test_a_slider_position_gives_a_course_its_image_and_ranked_designs(app: Explorer) -> None:
    low = select(app, 0.02, release=False)
    again = select(app, 0.02, release=False)
    high = select(app, 0.15, release=False)
    assert low["designs"] == again["designs"] and low["heightmap"] == again["heightmap"]
    for view, height in ((low, 0.02), (high, 0.15)):
        estimates = [d["estimate"] for d in view["designs"]]
        assert estimates == sorted(estimates, reverse=True) and len(estimates) >= 3
        # Each bar carries the estimate's standard deviation (None: an uncalibrated network).
        assert all(d["std"] is None or d["std"] > 0 for d in view["designs"])
        assert 0.25 * height <= view["terrain"]["max_height_m"] <= height + 1e-6
        assert sum(d["count"] for d in view["designs"]) + view["invalid_samples"] <= 100
        png = base64.b64decode(view["heightmap"].split(",", 1)[1])
        assert Image.open(io.BytesIO(png)).size == (640, 160)  # 16 x 4 m, 2 px per 5 cm cell
    # Same seed and density: the same blocks, taller; the picture changes with them.
    assert low["heightmap"] != high["heightmap"]
    assert "outside_training" in high["terrain"] and not high["terrain"]["outside_training"]
    far = select(app, 0.19, release=False)
    assert "height 0.190 m" in far["terrain"]["outside_training"][0]


def test_a_release_drives_the_top_design_and_a_newer_one_cancels_it(app: Explorer) -> None:
    first = select(app, 0.02)
    job, design = first["live_job"], first["designs"][0]["design"]
    steps = []
    for event in events(app):
        if event["job"] == job and event.get("image"):
            assert event["design"] == design
            frame = Image.open(io.BytesIO(base64.b64decode(event["image"].split(",", 1)[1])))
            assert frame.size == (320, 240)
            steps.append(event["step"])
        if len(steps) >= 5:
            break
    assert steps == sorted(steps) and steps[-1] > steps[0]
    _, before = call(app, "api/health")
    second = select(app, 0.15)
    assert second["live_job"] > job
    health = wait_for_health(app, "cancelled", before["cancelled"], 10)
    # The stale drive stopped in its first trial, a few steps after the last frame seen,
    # not at the end of its 150 steps.
    assert health["cancelled"] > before["cancelled"]
    assert health["last_cancel"]["job"] == job and health["last_cancel"]["trial"] == 0
    assert steps[-1] <= health["last_cancel"]["step"] < 100, health["last_cancel"]
    for event in events(app):
        assert event["job"] >= second["live_job"]
        if event.get("image") and event["step"] >= 3:
            assert event["design"] == second["designs"][0]["design"]
            assert event["distance"] != 0.0
            break


def test_a_clicked_design_drives_on_the_released_terrain(app: Explorer) -> None:
    select(app, 0.05)
    status, answer = call(app, "api/simulate", {"design": "lwl"})
    assert status == 200 and answer["design"] == "lwl"
    for event in events(app):
        if event["job"] == answer["live_job"] and event.get("image"):
            assert event["design"] == "lwl"
            break
    status, _ = call(app, "api/stop", {})
    assert status == 200
    # What the worker sent before it stopped is not shown after the stop.
    for _ in range(2):
        time.sleep(0.5)
        for event in events(app):
            assert event["state"] == "cancelled" and event["job"] == answer["live_job"]
            break


def test_concurrent_releases_leave_the_newest_one_driving(app: Explorer) -> None:
    """Releases racing each other (slow new courses against quick ones): the live view ends
    up on the release that arrived last among those that started a drive."""
    from concurrent.futures import ThreadPoolExecutor

    heights = [0.01 + 0.011 * i for i in range(12)]
    with ThreadPoolExecutor(6) as pool:
        views = list(pool.map(lambda h: select(app, h, seed=7), heights))
    jobs = [v["live_job"] for v in views if v["live_job"] is not None]
    newest = max(jobs)
    driving = next(v for v in views if v["live_job"] == newest)
    for event in events(app):
        assert event["job"] == newest, (event["job"], jobs)
        if event.get("image"):
            assert event["design"] == driving["designs"][0]["design"]
            break
    status, answer = call(app, "api/simulate", {"design": "www"})
    assert status == 200 and answer["live_job"] > newest


BAD_REQUESTS = [
    ("height too high", "api/select", {"height": 5, "density": 2, "seed": 0}, 400, "height=5"),
    ("height negative", "api/select", {"height": -1, "density": 2, "seed": 0}, 400, "height=-1"),
    ("density zero", "api/select", {"height": 0.1, "density": 0, "seed": 0}, 400, "density=0"),
    ("seed fraction", "api/select", {"height": 0.1, "density": 2, "seed": 1.5}, 400, "seed=1.5"),
    ("seed negative", "api/select", {"height": 0.1, "density": 2, "seed": -3}, 400, "seed=-3"),
    ("height text", "api/select", {"height": "tall", "density": 2, "seed": 0}, 400, "'tall'"),
    ("height bool", "api/select", {"height": True, "density": 2, "seed": 0}, 400, "height=True"),
    ("height missing", "api/select", {"density": 2, "seed": 0}, 400, "height: missing"),
    (
        "release text",
        "api/select",
        {"height": 0.1, "density": 2, "seed": 0, "release": "y"},
        400,
        "release='y'",
    ),
    ("not an object", "api/select", [1, 2], 400, "must be a JSON object"),
    ("unknown design", "api/simulate", {"design": "lxl"}, 400, "'x'"),
    ("invalid design", "api/simulate", {"design": "nln"}, 400, "nln"),
    ("design missing", "api/simulate", {}, 400, "design=None"),
    ("checkpoint missing", "api/checkpoint", {"checkpoint": "/no/such.pt"}, 400, "/no/such.pt"),
    ("checkpoint empty", "api/checkpoint", {"checkpoint": " "}, 400, "checkpoint"),
    ("checkpoint run id", "api/checkpoint", {"checkpoint": "abc123"}, 400, "no such file"),
    ("checkpoint model", "api/checkpoint", {"checkpoint": "models:/m/1"}, 400, "no such file"),
    ("huge integer", "api/select", {"height": 10**400, "density": 2, "seed": 0}, 400, "range"),
    ("huge seed", "api/select", {"height": 0.1, "density": 2, "seed": 10**30}, 400, "range"),
]


@pytest.mark.parametrize(
    ("name", "path", "body", "status", "text"), BAD_REQUESTS, ids=[b[0] for b in BAD_REQUESTS]
)
def test_bad_requests_are_refused_by_name_and_the_app_keeps_running(
    app: Explorer, name: str, path: str, body: Any, status: int, text: str
) -> None:
    code, answer = call(app, path, body)
    assert code == status, answer
    assert text in answer["error"], answer
    assert call(app, "api/health")[0] == 200


@pytest.mark.parametrize(
    ("raw", "text"),
    [
        (b"{not json", "not JSON"),
        (b'{"height": NaN, "density": 2, "seed": 0}', "NaN"),
        (b"[" * 30_000 + b"]" * 30_000, "nested too deeply"),
    ],
    ids=["broken", "nan", "nested"],
)
def test_malformed_json_is_refused(app: Explorer, raw: bytes, text: str) -> None:
    code, answer = call(app, "api/select", raw=raw, headers={"Content-Type": "application/json"})
    assert code == 400 and text in answer["error"], answer


@pytest.mark.parametrize(
    ("headers", "status", "text"),
    [
        ({"Origin": "http://evil.example"}, 403, "http://evil.example are not allowed"),
        ({"Sec-Fetch-Site": "cross-site"}, 403, "cross-site requests are not allowed"),
        ({"Content-Type": "text/plain"}, 415, "content type 'text/plain'"),
    ],
    ids=["foreign-origin", "cross-site", "simple-request"],
)
def test_requests_from_other_sites_are_refused(
    app: Explorer, headers: dict[str, str], status: int, text: str
) -> None:
    """A page elsewhere can send simple POSTs to 127.0.0.1; none of them changes anything."""
    body = json.dumps({"height": 0.1, "density": 2, "seed": 0}).encode()
    code, answer = call(app, "api/select", raw=body, headers={**headers, "X-Designrl": "0"})
    assert code == status and text in answer["error"], answer
    assert call(app, "api/stop", raw=b"{}", headers={**headers, "X-Designrl": "0"})[0] == status


@pytest.mark.parametrize("host", ["localhost", "[::1]", "127.0.0.1"])
def test_the_loopback_names_are_served(app: Explorer, host: str) -> None:
    port = app.url.rstrip("/").rsplit(":", 1)[1]
    request = urllib.request.Request(app.url + "api/info", headers={"Host": f"{host}:{port}"})
    with urllib.request.urlopen(request, timeout=30) as response:
        assert response.status == 200


def test_allowed_host_names_follow_the_bound_address() -> None:
    from designrl.apps.explorer.app import allowed_hosts

    assert allowed_hosts("0.0.0.0") == ["*"] and allowed_hosts("::") == ["*"]
    assert "[fd00::5]" in allowed_hosts("fd00::5") and "10.1.2.3" in allowed_hosts("10.1.2.3")
    assert "evil.example" not in allowed_hosts("127.0.0.1")


def test_a_failed_drive_is_an_error_and_the_simulator_stays_up() -> None:
    """A drive the simulator cannot run (here a design it cannot parse, as from a bug) is
    reported as that drive's error; the same worker drives the next one."""
    from designrl.apps.explorer.live import ERROR, RUNNING, LiveSimulator
    from designrl.config.loading import load_config
    from designrl.sim.terrain import make_height_map

    config = load_config(["explore.speed=4"])
    live = LiveSimulator(config)
    live.start()
    try:
        worker = live.pid
        height_map = make_height_map(config.terrain)
        live.submit("lxl", height_map)
        deadline = time.monotonic() + 30
        while live.snapshot().state != ERROR and time.monotonic() < deadline:
            time.sleep(0.05)
        state = live.snapshot()
        assert state.state == ERROR and "the simulation failed" in state.message, state
        live.submit("lwl", height_map)
        while live.snapshot().frames < 3 and time.monotonic() < deadline:
            time.sleep(0.05)
        state = live.snapshot()
        assert state.state == RUNNING and state.frames >= 3 and live.pid == worker
        assert live.restarts == 0
    finally:
        live.close()
    assert _gone(worker)


def test_a_foreign_host_name_is_refused(app: Explorer) -> None:
    """DNS rebinding: another name pointed at 127.0.0.1 reaches the app but is refused."""
    request = urllib.request.Request(app.url + "api/info", headers={"Host": "evil.example"})
    with pytest.raises(urllib.error.HTTPError) as refused:
        urllib.request.urlopen(request, timeout=30)
    assert refused.value.code == 400
    assert call(app, "api/info")[0] == 200


def _bomb_png() -> bytes:
    """A PNG of a few dozen bytes whose header claims 20000 x 20000 pixels."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        crc = zlib.crc32(kind + data)
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)

    header = struct.pack(">IIBBBBB", 20000, 20000, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IEND", b"")


def _npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def _upload(app: Explorer, name: str, data: bytes, **params: str) -> tuple[int, Any]:
    query = urllib.parse.urlencode({"name": name, **params})
    return call(app, f"api/upload?{query}", raw=data)


def test_an_uploaded_height_map_is_read_ranked_and_driven(app: Explorer) -> None:
    grid = np.zeros((40, 200))
    grid[:, 100:110] = 0.12  # a 12 cm wall across the course, 9 m ahead of the start
    text = "\n".join(",".join(f"{v:.3f}" for v in row) for row in grid).encode()
    code, view = _upload(app, "wall.csv", text, cell_size="0.1")
    assert code == 200, view
    assert view["terrain"]["source"] == "upload" and view["terrain"]["file"] == "wall.csv"
    assert view["terrain"]["max_height_m"] == pytest.approx(0.12)
    assert view["terrain"]["cells"] == [200, 40] and view["designs"] and view["live_job"]
    for event in events(app):
        if event["job"] == view["live_job"] and event.get("image") and event["step"] >= 2:
            assert event["design"] == view["designs"][0]["design"]
            break


def test_an_uploaded_scan_is_gridded_and_says_how(app: Explorer, tmp_path: Path) -> None:
    """A tilted PLY scan of a known 8 x 2 m course: gridded at the form's cell size,
    levelled, and the page told what was done."""
    from designrl.config.loading import load_config
    from designrl.sim.terrain import generate_height_map
    from tests.scans import scan_of, write_ply

    known = generate_height_map(
        load_config(
            ["terrain=high", "terrain.seed=4", "terrain.length=8", "terrain.width=2"]
        ).terrain
    )
    data = write_ply(scan_of(known, points_per_cell=2, seed=3), tmp_path / "scan.ply").read_bytes()
    code, view = _upload(app, "scan.ply", data, cell_size="0.05")
    assert code == 200, view
    terrain = view["terrain"]
    assert terrain["cells"] == [160, 40] and terrain["cell_size_m"] == 0.05
    # The 4 deg tilt, within 0.1 deg from the 16 ground patches of so small a scan.
    assert re.search(r"levelled by (3\.9|4\.0|4\.1) deg", terrain["notes"]), terrain["notes"]
    assert "upload" not in terrain["notes"]
    assert terrain["max_height_m"] == pytest.approx(known.max_height, abs=0.01)
    assert view["designs"]


def test_a_route_over_an_uploaded_site_is_cut_into_segments_and_ranked(app: Explorer) -> None:
    """A 30 x 8 m site at 10 cm cells, flat in its west half and with a 12 cm wall across
    its east half; a 27 m route across it: two course windows, the second over the wall."""
    site = np.zeros((80, 300), np.float32)  # rows are y (top row = north), columns x
    site[:, 200:204] = 0.12
    code, view = _upload(app, "site.npy", _npy(site), cell_size="0.1")
    assert code == 200, view
    route = b"waypoints: [[1.0, 4.0], [15.0, 4.0], [28.0, 5.0]]\n"
    code, answer = call(app, "api/route?name=route.yaml", raw=route)
    assert code == 200, answer
    assert answer["route"] == "route.yaml" and answer["map_file"] == "site.npy"
    assert answer["rule"] == "min" and answer["length_m"] == pytest.approx(27.04, abs=0.01)
    first, second = answer["segments"]
    # Each window runs along the chord of its 15 m of route: nearly east for the first.
    assert first["start_m"] == [1.0, 4.0] and 0 <= first["heading_deg"] < 1
    assert second["heading_deg"] > 0 and second["length_m"] == pytest.approx(15.0)
    designs = answer["designs"]
    assert {d["design"] for d in designs} == {d["design"] for d in app_designs(app)}
    worst = [d["worst"] for d in designs]
    assert worst == sorted(worst, reverse=True)
    assert all(d["worst"] == min(d["per_segment"]) and len(d["per_segment"]) == 2 for d in designs)
    picture = Image.open(io.BytesIO(base64.b64decode(answer["image"].split(",", 1)[1])))
    assert picture.width > 600 and picture.height > 400
    # A bad route is refused in one line under its own name; the app goes on.
    code, refused = call(app, "api/route?name=route.kml", raw=route)
    assert code == 400 and "unknown format '.kml'" in refused["error"]
    code, refused = call(app, "api/route?name=bad.yaml", raw=b"waypoints: [[1, 2]]\n")
    assert code == 400 and "'bad.yaml'" in refused["error"], refused
    assert "waypoints" in refused["error"] and "\n" not in refused["error"]
    code, refused = call(app, "api/route?name=far.yaml", raw=b"start: [500, 500]\nheading_deg: 0\n")
    assert code == 400 and "beyond" in refused["error"], refused


def app_designs(app: Explorer) -> list[dict[str, Any]]:
    _, info = call(app, "api/info")
    return list(info["designs"])


@pytest.mark.parametrize(
    ("name", "data", "params", "status", "text"),
    [
        ("map.dem", b"II*\x00", {}, 400, "unknown format '.dem'"),
        ("map.tif", b"II*\x00", {}, 400, "'map.tif': not a readable GeoTIFF"),
        ("scan.ply", b"ply\nformat nonsense\n", {}, 400, "'scan.ply': not a readable PLY"),
        ("fake.png", b"this is not a PNG", {}, 400, "'fake.png': not a readable PNG"),
        ("words.csv", b"low,high\nmid,flat\n", {}, 400, "'words.csv': not a numeric grid"),
        ("inf.csv", b"0,0,0\n0,inf,0\n0,0,0\n", {}, 400, "non-finite heights"),
        ("empty.npy", b"", {}, 400, "empty"),
        ("line.csv", b"1,2,3\n", {}, 400, "is not a 2-D grid"),
        ("scale.csv", b"0,0\n0,0\n", {"cell_size": "-1"}, 400, "cell_size=-1"),
        ("scale.csv", b"0,0\n0,0\n", {"cell_size": "1e308"}, 400, "cell_size=1e+308"),
        ("scale.csv", b"0,0\n0,0\n", {"height_scale": "x"}, 400, "height_scale='x'"),
        ("bomb.png", _bomb_png(), {}, 400, "'bomb.png': not a readable PNG"),
        (
            "wide.npy",
            _npy(np.zeros((600, 600), np.uint8)),
            {},
            400,
            "360000 cells is over the limit of 262144",
        ),
        ("", b"0,0\n0,0\n", {}, 400, "name: missing"),
    ],
    ids=[
        "format",
        "not-geotiff",
        "not-ply",
        "not-png",
        "words",
        "inf",
        "empty",
        "1d",
        "cell",
        "cell-huge",
        "scale",
        "bomb",
        "too-many-cells",
        "no-name",
    ],
)
def test_a_bad_upload_is_refused_by_name(
    app: Explorer, name: str, data: bytes, params: dict[str, str], status: int, text: str
) -> None:
    code, answer = _upload(app, name, data, **params)
    assert code == status, answer
    assert text in answer["error"], answer
    assert select(app, 0.05, release=False)["designs"]


def test_an_upload_over_the_limit_is_refused_before_its_body_is_read(app: Explorer) -> None:
    """The headers announce 2 MB against the 0.5 MB limit: the answer comes at once, without
    the app waiting for (or reading) the body."""
    host, port = app.url.split("//", 1)[1].rstrip("/").split(":")
    with socket.create_connection((host, int(port)), timeout=30) as connection:
        connection.sendall(
            b"POST /api/upload?name=big.csv HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Designrl: 1\r\n"
            b"Content-Length: 2000000\r\n\r\n0,0,0,0,"
        )
        answer = ""
        while not answer.endswith("}"):
            chunk = connection.recv(65536).decode()
            if not chunk:
                break
            answer += chunk
    assert answer.startswith("HTTP/1.1 413"), answer
    assert "request body of 2000000 bytes is over 524288 bytes" in answer
    assert select(app, 0.05, release=False)["designs"]


def _checkpoint_with_other_grid(folder: Path) -> Path:
    """The reference network's config with a 25 x 10 observation grid and a network of
    that shape: a valid checkpoint, for another observation grid."""
    from designrl.rl.checkpoint import load_checkpoint, save_checkpoint
    from designrl.rl.network import QNetwork
    from designrl.select.reference import reference_checkpoint

    payload = load_checkpoint(reference_checkpoint())
    config = json.loads(payload["config"])
    config["train"]["terrain"]["observation"]["shape"] = [25, 10]
    dqn = config["dqn"]
    from designrl.select.selector import _space_from
    from designrl.sim.design import DesignSpace

    space: DesignSpace = _space_from(config["design_space"])
    network = QNetwork(
        [25, 10],
        space.state_size,
        space.n_modules,
        dqn["conv_channels"],
        dqn["kernel_size"],
        dqn["hidden_sizes"],
        heads=dqn["heads"],
    )
    path = folder / "other_grid.pt"
    save_checkpoint(
        {**payload, "config": json.dumps(config), "network": network.state_dict()}, path
    )
    return path


def test_a_mismatched_checkpoint_is_refused_and_the_current_one_kept(
    app: Explorer, tmp_path: Path
) -> None:
    _, before = call(app, "api/info")
    code, answer = call(
        app, "api/checkpoint", {"checkpoint": str(_checkpoint_with_other_grid(tmp_path))}
    )
    assert code == 400 and "observation grid" in answer["error"], answer
    assert call(app, "api/info")[1]["network"] == before["network"]
    assert select(app, 0.05, release=False)["designs"]
    from designrl.select.reference import reference_checkpoint

    code, network = call(app, "api/checkpoint", {"checkpoint": str(reference_checkpoint())})
    assert code == 200 and network["episodes"] > 0


def test_a_mismatched_checkpoint_at_start_is_one_line_exit_2(tmp_path: Path) -> None:
    path = _checkpoint_with_other_grid(tmp_path)
    result = run_designrl(tmp_path, "explore", f"checkpoint={path}", timeout=120)
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and "observation grid" in result.stderr


def test_a_killed_simulator_is_restarted_and_its_drive_resumed(app: Explorer) -> None:
    view = select(app, 0.05)
    _, health = call(app, "api/health")
    os.kill(health["simulator_pid"], signal.SIGKILL)
    after = wait_for_health(app, "restarts", health["restarts"], 60)
    assert after["restarts"] == health["restarts"] + 1
    assert after["simulator_pid"] != health["simulator_pid"]
    # The drive starts again in the new simulator and its frames arrive.
    for event in events(app):
        restarted = "restarted" in event["message"] and event["job"] == view["live_job"]
        if restarted and event.get("image") and event["step"] >= 2:
            break


def _gone(pid: int) -> bool:
    """No such process, or only its exit status left (this container's PID 1 may not reap)."""
    try:
        return "zombie" in Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return True


@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "term"])
def test_stopping_the_app_stops_its_simulator(tmp_path: Path, stop_signal: int) -> None:
    """Ctrl-C as a terminal sends it (to the whole process group, the simulator too) or a
    SIGTERM, with a page's event stream open and a drive running."""
    with explorer(tmp_path) as running:
        _, health = call(running, "api/health")
        worker = health["simulator_pid"]
        select(running, 0.1)
        stream = urllib.request.urlopen(running.url + "api/live", timeout=30)
        stream.readline()
        started = time.monotonic()
        if stop_signal == signal.SIGINT:
            os.killpg(running.process.pid, signal.SIGINT)
        else:
            running.process.send_signal(stop_signal)
        assert running.process.wait(timeout=30) == 0, running.stderr()
        assert time.monotonic() - started < 10
        # Checked before the harness kills the process group: the app itself ended it.
        deadline = time.monotonic() + 5
        while not _gone(worker) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _gone(worker), "the simulator outlived the app"
        assert "Traceback" not in running.stderr() and "ERROR" not in running.stderr()
        assert "starting another" not in running.stderr()
        stream.close()


@pytest.mark.parametrize("driving", [False, True], ids=["idle", "driving"])
def test_a_simulator_whose_app_was_killed_exits_by_itself(tmp_path: Path, driving: bool) -> None:
    """SIGKILL leaves the app no chance to clean up; the orphaned simulator notices, idle
    or in the middle of a drive (3 trials would take 37 s)."""
    with explorer(tmp_path) as running:
        worker = call(running, "api/health")[1]["simulator_pid"]
        if driving:
            view = select(running, 0.1)
            for event in events(running):
                if event["job"] == view["live_job"] and event.get("image"):
                    break
        os.kill(running.process.pid, signal.SIGKILL)
        running.process.wait(timeout=30)
        deadline = time.monotonic() + 10
        while not _gone(worker) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _gone(worker), "the orphaned simulator is still running"


def test_a_busy_port_is_one_line_exit_2(tmp_path: Path) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        result = run_designrl(tmp_path, "explore", f"explore.port={port}", timeout=120)
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1
    assert f"explore.host='127.0.0.1', explore.port={port}: cannot listen" in result.stderr


def test_desktop_mode_without_a_display_is_one_line_exit_2(tmp_path: Path) -> None:
    env = {k: v for k, v in clean_env().items() if k != "DISPLAY"}
    result = run_designrl(tmp_path, "explore", "gui=pybullet", env=env, timeout=120)
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1
    assert "gui=pybullet needs a display and DISPLAY is not set" in result.stderr
    result = run_designrl(tmp_path, "explore", "gui=pybullet", env={**env, "DISPLAY": ":97"})
    assert result.returncode == 2 and "cannot open the display DISPLAY=':97'" in result.stderr


def test_desktop_mode_opens_the_pybullet_window_with_the_same_selection(tmp_path: Path) -> None:
    xvfb = shutil.which("xvfb-run")
    if xvfb is None:
        if REQUIRE_SYSTEM_TOOLS:
            pytest.fail("xvfb-run is not installed (apt-get install xvfb)")
        pytest.skip("xvfb-run is not installed (apt-get install xvfb)")
    import subprocess
    import sys

    result = subprocess.run(
        [
            xvfb,
            "-a",
            sys.executable,
            "-m",
            "designrl",
            "explore",
            "gui=pybullet",
            "explore.max_seconds=40",  # room for a first trial on a loaded machine
            "explore.speed=4",
            "explore.height=0.12",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=clean_env(),
        timeout=300,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    lines = [line for line in result.stdout.splitlines() if "driving" in line]
    assert lines and lines[0].startswith("tallest block 0.120 m, density 2.00 /m2, seed 0: ")
    driven = lines[0].rsplit("driving ", 1)[1]
    # The window's selection is the page's: the same course, the same sampling tree.
    with explorer(tmp_path) as running:
        view = select(running, 0.12, release=False)
    assert driven == view["designs"][0]["design"]
    assert any(" trial 1: " in line for line in result.stdout.splitlines()), result.stdout


def test_check_by_simulation_gives_designrl_ranks_numbers(app: Explorer, tmp_path: Path) -> None:
    """ "Check by simulation" simulates every valid design on the released course in the
    worker; its results are exactly what ``designrl rank`` finds for that course."""
    from designrl.apps.explorer.controls import spacing_for

    select(app, 0.12, seed=3)
    status, answer = call(app, "api/check", {})
    assert status == 200 and answer["designs"] == 12
    progress = []
    for event in events(app, within_s=240):
        if event["job"] != answer["live_job"]:
            continue
        assert event["check"] and event["design"] is None
        progress.append(event["progress"][0])
        if event["state"] == "done":
            simulated = event["simulated"]
            break
    assert progress == sorted(progress) and progress[-1] == 12 and len(set(progress)) > 2
    spacing = spacing_for(2.0)
    result = run_designrl(
        tmp_path,
        "rank",
        "terrain.max_block_height=[0.12,0.12]",
        f"terrain.min_block_distance=[{spacing!r},{spacing!r}]",
        "terrain.seed=3",
        "output=json",
        timeout=600,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    ranked = {d["design"]: d["mean"] for d in json.loads(result.stdout)["designs"]}
    assert {d: r["mean"] for d, r in simulated.items()} == pytest.approx(ranked, abs=1e-3)
