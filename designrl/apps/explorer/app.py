"""The explorer's web app: a JSON API, a server-sent event stream of the live view, and the
static page, served by uvicorn on 127.0.0.1.

Routes (every error is JSON ``{"error": "..."}`` with a 4xx status naming the problem; the
app keeps running):

- ``GET /``: the page. ``GET /api/info``: slider ranges, designs, the loaded network.
- ``POST /api/select`` ``{height, density, seed, release}``: a new course and its ranked
  designs; a released slider (``release: true``) also starts the top design in the live view.
- ``POST /api/upload?name=&cell_size=&height_scale=`` (the file as the body): the same for an
  uploaded height map.
- ``POST /api/route?name=`` (a YAML or GeoJSON route file as the body): the last uploaded map
  cut into course windows along the route, the network's best design on each segment and
  for the whole route, and the map with the route drawn.
- ``POST /api/simulate`` ``{design}``: drive another design on the current terrain.
- ``POST /api/check``: simulate every valid design on the current terrain (3 trials each,
  as ``designrl rank``), results streamed as they come, to check the network's ranking.
- ``POST /api/stop``: stop the live view. ``POST /api/checkpoint`` ``{checkpoint}``: load
  another network.
- ``GET /api/live``: server-sent events, one per live-view change, frames as JPEG data URLs.
  ``GET /api/live/frame.jpg``: the latest frame.
"""

from __future__ import annotations

import base64
import contextlib
import itertools
import json
import logging
import math
import signal
import socket
import sys
import threading
from collections.abc import AsyncIterator, Awaitable, Callable
from pathlib import Path
from typing import Any, Protocol

import torch
import uvicorn
from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException
from starlette.middleware import Middleware
from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response, StreamingResponse
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from designrl.apps.explorer.controls import parse_controls
from designrl.apps.explorer.live import LiveSimulator
from designrl.apps.explorer.session import ExplorerSession, Terrain
from designrl.apps.explorer.views import (
    CheckAnswer,
    Health,
    SelectAnswer,
    SimulateAnswer,
    UploadAnswer,
)
from designrl.config.schema import AppConfig
from designrl.errors import UsageError, first_line

log = logging.getLogger(__name__)
STATIC_DIR = Path(__file__).resolve().parent / "static"
DEFAULT_PORT = 8765
MAX_JSON_BYTES = 64 * 1024
KEEPALIVE_S = 15.0


class ApiError(Exception):
    """A request the API refuses, with its status code."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status


Handler = Callable[[Request], Awaitable[Response]]


class JsonRecord(Protocol):
    """A view or answer (``views``): anything that gives its JSON object."""

    def to_json(self) -> dict[str, Any]: ...


def _json(record: JsonRecord) -> JSONResponse:
    """The one place a record becomes the response body."""
    return JSONResponse(record.to_json())


def _api(handler: Handler) -> Handler:
    """Every refusal becomes ``{"error": ...}`` with its 4xx status; a bug becomes a 500
    with its first line, logged with its traceback, and the next request is served."""

    async def wrapped(request: Request) -> Response:
        try:
            return await handler(request)
        except UsageError as error:
            return JSONResponse({"error": str(error)}, status_code=400)
        except ApiError as error:
            return JSONResponse({"error": str(error)}, status_code=error.status)
        except Exception as error:
            log.exception("explorer request %s failed", request.url.path)
            return JSONResponse({"error": f"internal error: {first_line(error)}"}, status_code=500)

    return wrapped


async def _read_body(request: Request, limit: int) -> bytes:
    """The body, refused with 413 once it passes ``limit`` bytes (not after reading it all)."""
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit:
        raise ApiError(413, f"request body of {int(declared)} bytes is over {limit} bytes")
    body = bytearray()
    async for chunk in request.stream():
        body += chunk
        if len(body) > limit:
            raise ApiError(413, f"request body is over the limit of {limit} bytes")
    return bytes(body)


def _reject_constant(name: str) -> Any:
    raise UsageError(f"request body: {name} is not a number JSON allows")


async def _json_object(request: Request) -> dict[str, Any]:
    body = await _read_body(request, MAX_JSON_BYTES)
    try:
        payload = json.loads(body or b"{}", parse_constant=_reject_constant)
    except UsageError:
        raise
    except (ValueError, UnicodeDecodeError) as error:
        raise UsageError(f"request body is not JSON ({error})") from None
    except RecursionError:
        raise UsageError("request body is nested too deeply") from None
    if not isinstance(payload, dict):
        raise UsageError(f"request body must be a JSON object, not {type(payload).__name__}")
    return payload


def _query_number(request: Request, key: str, default: float) -> float:
    text = request.query_params.get(key)
    if text is None or text == "":
        return default
    try:
        value = float(text)
    except ValueError:
        raise UsageError(f"{key}={text!r}: must be a number") from None
    if not math.isfinite(value):
        raise UsageError(f"{key}={text!r}: must be a finite number")
    return value


def _same_origin_only(request: Request) -> None:
    """Only the explorer's own page may change its state.

    The app has no login, and a web page from anywhere can send simple POST requests to
    127.0.0.1. A JSON content type (or, for uploads, the ``X-Designrl`` header) cannot be
    sent cross-site without a CORS preflight, which this app never grants; a foreign
    ``Origin`` is refused too.
    """
    origin = request.headers.get("origin")
    host = request.headers.get("host", "").lower()
    if origin is not None and origin.split("://", 1)[-1].lower() != host:
        raise ApiError(403, f"requests from {origin} are not allowed (only this app's page)")
    if request.headers.get("sec-fetch-site") == "cross-site":
        raise ApiError(403, "cross-site requests are not allowed (only this app's page)")
    kind = request.headers.get("content-type", "").split(";", 1)[0].strip().lower()
    if kind != "application/json" and request.headers.get("x-designrl") != "1":
        raise ApiError(
            415,
            f"content type {kind or '(none)'!r}: send application/json (uploads: X-Designrl: 1)",
        )


def allowed_hosts(bound: str) -> list[str]:
    """Host names requests may use: the loopback names and the bound address. Bound to every
    interface, any name (others reach it by this machine's names; the origin checks still
    hold)."""
    if bound in ("0.0.0.0", "::", ""):
        return ["*"]
    names = ["127.0.0.1", "localhost", "[::1]", bound.lower()]
    return [*names, f"[{bound.lower()}]"] if ":" in bound else names


def create_app(
    session: ExplorerSession, live: LiveSimulator, shutting_down: threading.Event | None = None
) -> Starlette:
    """The app. ``shutting_down``, once set, ends the event streams, so a page left open
    does not hold up the server's exit."""
    config = session.config
    shutting_down = shutting_down or threading.Event()
    upload_limit = int(config.explore.max_upload_mb * 1024 * 1024)
    # Releases start the live view in the order they arrived, whatever order their course
    # generation finishes in: a slow older release never replaces a newer one.
    order_lock = threading.Lock()
    arrivals = itertools.count(1)
    started = [0]

    def arrival() -> int:
        with order_lock:
            return next(arrivals)

    def start_live(
        terrain: Terrain, design: str | None, seed: int, number: int, check: bool = False
    ) -> int | None:
        """Drive ``design`` on ``terrain`` (the released one becomes the current terrain), or
        check the ranking there, replacing the stale run; returns the job, or None when a
        newer request drives."""
        with order_lock:
            if number < started[0]:
                return None
            started[0] = number
            session.make_current(terrain)
            if design is None and not check:
                live.stop()
                return None
            return live.submit(design, terrain.height_map, seed, check)

    def current_terrain() -> Terrain:
        """The terrain a click or a check runs on: the last one released."""
        if session.current is None:
            raise ApiError(409, "no terrain yet: move a slider or upload a height map first")
        return session.current

    async def index(request: Request) -> Response:
        return FileResponse(STATIC_DIR / "index.html", headers={"Cache-Control": "no-cache"})

    @_api
    async def info(request: Request) -> Response:
        return _json(session.info())

    @_api
    async def select(request: Request) -> Response:
        _same_origin_only(request)
        number = arrival()
        payload = await _json_object(request)
        controls = parse_controls(payload, config.explore)
        release = payload.get("release", True)
        if not isinstance(release, bool):
            raise UsageError(f"release={release!r}: must be true or false")

        def work() -> SelectAnswer:
            terrain = session.generated(controls)
            view = session.select(terrain, controls.seed)
            job = start_live(terrain, view.top_design, controls.seed, number) if release else None
            return SelectAnswer(view, release, job, payload.get("request"))

        return _json(await run_in_threadpool(work))

    @_api
    async def upload(request: Request) -> Response:
        _same_origin_only(request)
        number = arrival()
        name = request.query_params.get("name", "")
        if not name:
            raise UsageError("name: missing (the uploaded file's name, for its format)")
        cell_size = _query_number(request, "cell_size", config.terrain.file_cell_size)
        height_scale = _query_number(request, "height_scale", config.terrain.file_height_scale)
        data = await _read_body(request, upload_limit)

        def work() -> UploadAnswer:
            terrain = session.uploaded(name, data, cell_size, height_scale)
            view = session.select(terrain, config.seed)
            return UploadAnswer(view, start_live(terrain, view.top_design, config.seed, number))

        return _json(await run_in_threadpool(work))

    @_api
    async def route(request: Request) -> Response:
        _same_origin_only(request)
        name = request.query_params.get("name", "")
        if not name:
            raise UsageError("name: missing (the route file's name, for its format)")
        data = await _read_body(request, upload_limit)
        return _json(await run_in_threadpool(session.route, name, data))

    @_api
    async def simulate(request: Request) -> Response:
        _same_origin_only(request)
        number = arrival()
        payload = await _json_object(request)
        text = payload.get("design")
        if not isinstance(text, str):
            raise UsageError(f"design={text!r}: give module letters, e.g. 'lwl'")
        design = session.space.parse(text)
        why = session.space.why_invalid(design)
        if why:
            raise UsageError(f"design={text!r}: {why}")
        terrain = current_terrain()
        job = await run_in_threadpool(start_live, terrain, str(design), config.seed, number)
        return _json(SimulateAnswer(job, str(design)))

    @_api
    async def check(request: Request) -> Response:
        """Simulate every valid design on the current terrain, as ``designrl rank`` would."""
        _same_origin_only(request)
        number = arrival()
        terrain = current_terrain()
        job = await run_in_threadpool(start_live, terrain, None, config.seed, number, True)
        return _json(CheckAnswer(job, len(session.space.valid_designs())))

    @_api
    async def stop(request: Request) -> Response:
        _same_origin_only(request)
        live.stop()
        return JSONResponse({"stopped": True})

    @_api
    async def checkpoint(request: Request) -> Response:
        _same_origin_only(request)
        payload = await _json_object(request)
        source = payload.get("checkpoint")
        if not isinstance(source, str):
            raise UsageError(f"checkpoint={source!r}: give the path of a checkpoint file")
        return _json(await run_in_threadpool(session.load_checkpoint, source))

    async def live_frame(request: Request) -> Response:
        state = live.snapshot()
        if state.frame is None:
            return JSONResponse({"error": "no frame yet"}, status_code=404)
        headers = {"X-Live-Job": str(state.job)}
        return Response(state.frame, media_type="image/jpeg", headers=headers)

    async def live_events(request: Request) -> Response:
        async def events() -> AsyncIterator[str]:
            version, sent_frame = -1, (0, -1)
            yield "retry: 1000\n\n"
            while not shutting_down.is_set() and not await request.is_disconnected():
                await live.wait_for_change(version, KEEPALIVE_S)
                if shutting_down.is_set():
                    break
                state = live.snapshot()
                if state.version == version:
                    yield ": keepalive\n\n"
                    continue
                version = state.version
                image = None  # each frame is sent once, with the first change that has it
                if state.frame is not None and (state.job, state.frames) != sent_frame:
                    sent_frame = (state.job, state.frames)
                    image = f"data:image/jpeg;base64,{base64.b64encode(state.frame).decode()}"
                yield f"data: {json.dumps(state.to_json(image))}\n\n"

        return StreamingResponse(
            events(),
            media_type="text/event-stream",
            headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"},
        )

    async def health(request: Request) -> Response:
        return _json(Health(live.pid, live.restarts, live.cancelled, live.last_cancel))

    return Starlette(
        # Routing's own refusals (no such path, another method) answer like every other
        # refusal of the API: a JSON error, not Starlette's plain text.
        exception_handlers={HTTPException: _http_error},
        # Answers only to the names this app is reached by: a DNS-rebinding page that
        # points its own name at 127.0.0.1 is refused.
        middleware=[
            Middleware(TrustedHostMiddleware, allowed_hosts=allowed_hosts(config.explore.host))
        ],
        routes=[
            Route("/", index),
            Route("/api/health", health),
            Route("/api/info", info),
            Route("/api/select", select, methods=["POST"]),
            Route("/api/upload", upload, methods=["POST"]),
            Route("/api/route", route, methods=["POST"]),
            Route("/api/simulate", simulate, methods=["POST"]),
            Route("/api/check", check, methods=["POST"]),
            Route("/api/stop", stop, methods=["POST"]),
            Route("/api/checkpoint", checkpoint, methods=["POST"]),
            Route("/api/live", live_events),
            Route("/api/live/frame.jpg", live_frame),
            Mount("/static", StaticFiles(directory=STATIC_DIR), name="static"),
        ],
    )


def bind(host: str, port: int | None) -> socket.socket:
    """A listening socket: the configured port, or 8765, or any free one if 8765 is taken."""
    candidates = [port] if port is not None else [DEFAULT_PORT, 0]
    error: OSError | None = None
    for candidate in candidates:
        try:
            family = socket.AF_INET6 if ":" in host else socket.AF_INET
            sock = socket.socket(family, socket.SOCK_STREAM)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind((host, candidate))
            sock.listen(128)
            sock.set_inheritable(True)
            return sock
        except OSError as failure:
            sock.close()
            error = failure
    shown = port if port is not None else DEFAULT_PORT
    raise UsageError(f"explore.host={host!r}, explore.port={shown}: cannot listen there ({error})")


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


class _Server(uvicorn.Server):
    """uvicorn's server, which also ends the open event streams when asked to stop: it
    waits for open connections, and a live view's stream never ends by itself."""

    def __init__(
        self, config: uvicorn.Config, shutting_down: threading.Event, live: LiveSimulator
    ) -> None:
        super().__init__(config)
        self.shutting_down = shutting_down
        self.live = live

    def handle_exit(self, sig: int, frame: Any) -> None:
        self.shutting_down.set()
        self.live.notifier.notify()
        super().handle_exit(sig, frame)


async def _http_error(request: Request, error: Exception) -> Response:
    assert isinstance(error, HTTPException)
    return JSONResponse(
        {"error": f"{request.method} {request.url.path}: {error.detail}"},
        status_code=error.status_code,
        headers=error.headers,
    )


def serve(session: ExplorerSession) -> int:
    """Run the web app until interrupted (Ctrl-C); the simulator process goes with it."""
    config: AppConfig = session.config
    explore = config.explore
    sock = bind(explore.host, explore.port)
    # Selection is a few small matrix products: one thread leaves the other core to the
    # live view's simulator.
    torch.set_num_threads(1)
    live = LiveSimulator(config)
    shutting_down = threading.Event()
    try:
        live.start()
        app = create_app(session, live, shutting_down)
        host, port = sock.getsockname()[:2]
        shown = f"[{host}]" if ":" in host else host
        print(f"designrl explorer: http://{shown}:{port}/  (Ctrl-C to stop)", flush=True)
        if host not in ("127.0.0.1", "::1", "localhost"):
            print(
                f"warning: listening on {host}, reachable by other machines with no authentication",
                file=sys.stderr,
                flush=True,
            )
        server = _Server(
            uvicorn.Config(app, log_level="warning", timeout_graceful_shutdown=2),
            shutting_down,
            live,
        )
        # uvicorn shuts down on Ctrl-C or SIGTERM, then raises the signal again. As
        # KeyboardInterrupt both end here, so the simulator is always stopped with the app.
        signal.signal(signal.SIGTERM, _interrupt)
        with contextlib.suppress(KeyboardInterrupt):
            server.run(sockets=[sock])
        print("designrl explorer stopped", flush=True)
    finally:
        live.close()
        sock.close()
    return 0
