"""Property-based fuzzing of the explorer's HTTP API: one real ``designrl explore`` process for
the module, and generated requests (paths under /api/, methods, JSON bodies of every shape,
raw bodies, content types, uploads of generated height-map files under any name, query
strings, same-site and foreign origins).

Every answer is below 500; a 4xx carries a JSON ``{"error": "..."}``; a 2xx from the API is
strict JSON (no NaN); and after every request ``GET /api/health`` still answers 200. Most
requests carry the headers the page sends (same origin, JSON content type, the upload
header), so they reach the handlers rather than the origin checks. The inputs come from
``tests/fuzz_strategies.py``; a fixed-seed sample runs by default, a long one in
``make fuzz``.
"""

from __future__ import annotations

import http.client
import json
import urllib.parse
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from tests.fuzz_strategies import (
    API_PATHS,
    QUERY_NUMBERS,
    TALLY,
    KnownOpen,
    good_bodies,
    good_uploads,
    json_bodies,
    long_run,
    raw_bodies,
    register_report,
    sample,
    terrain_files,
    texts,
    upload_names,
)
from tests.system.servers import Explorer, explorer

pytestmark = pytest.mark.slow
REQUEST_TIMEOUT_S = 20.0  # a loaded 2-core machine; the API answers in milliseconds
POSTS = {"select", "upload", "simulate", "check", "stop", "checkpoint"}
METHODS = ["GET", "POST", "PUT", "DELETE", "PATCH", "HEAD", "OPTIONS", "TRACE", "FOO"]


class PlainErrorBodyError(AssertionError):
    """A 4xx whose body is not a JSON ``{"error": ...}``."""


# Findings still open (counted, not failed, by the properties); none at present.
EXPLORER_OPEN: tuple[KnownOpen, ...] = ()


@pytest.fixture(scope="module", autouse=True)
def _tally_report(request: pytest.FixtureRequest) -> None:
    register_report(request.config)


@pytest.fixture(scope="module")
def app(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Explorer]:
    folder = tmp_path_factory.mktemp("fuzz-explore")
    # A small upload limit (the 413 path) and quick drives (each request replaces the last).
    with explorer(folder, "explore.max_upload_mb=0.25", "explore.speed=20") as running:
        yield running
        assert "Traceback" not in running.stderr(), running.stderr()[-3000:]


@dataclass(frozen=True)
class Request:
    method: str
    path: str  # with its query string
    body: bytes | None
    headers: dict[str, str]


@dataclass(frozen=True)
class Answer:
    status: int
    headers: dict[str, str]
    body: bytes


def send(app: Explorer, request: Request) -> Answer:
    """One request as it is, with no redirect followed and a short timeout."""
    host, port = app.url.split("//", 1)[1].rstrip("/").split(":")
    connection = http.client.HTTPConnection(host, int(port), timeout=REQUEST_TIMEOUT_S)
    try:
        connection.request(request.method, request.path, body=request.body, headers=request.headers)
        response = connection.getresponse()
        body = response.read()
        headers = {k.lower(): v for k, v in response.getheaders()}
        return Answer(response.status, headers, body)
    finally:
        connection.close()


def _origin(app: Explorer) -> str:
    return app.url.rstrip("/")


@st.composite
def api_paths(draw: st.DrawFn) -> str:
    kind = draw(st.integers(0, 19))
    if kind < 17:
        return "/api/" + draw(st.sampled_from(API_PATHS))
    if kind < 19:
        return draw(
            st.sampled_from(
                ["/api/select/", "/api//select", "/api/SELECT", "/api/select%00", "/api/",
                 "/api", "/api/../api/select", "/api/%2e%2e/static/explorer.js",
                 "/api/live/frame.jpg", "/api/live/x", "/api/live/", "/static/../../etc/passwd",
                 "/static/%2e%2e/app.py", "/static/explorer.js", "/", "/api/health/x",
                 "/api/select;x", "/api/select#x", "/api/" + "a" * 5000]
            )
        )  # fmt: skip
    return "/api/" + urllib.parse.quote(draw(texts(12)), safe="/")


@st.composite
def queries(draw: st.DrawFn, endpoint: str) -> str:
    params: dict[str, str] = {}
    if endpoint == "upload":
        if draw(st.integers(0, 9)):
            params["name"] = draw(upload_names())
        for key in ("cell_size", "height_scale"):
            if draw(st.booleans()):
                params[key] = draw(QUERY_NUMBERS)
    for _ in range(draw(st.integers(0, 2))):
        params[draw(texts(6))] = draw(texts(6))
    return "?" + urllib.parse.urlencode(params) if params else ""


@st.composite
def requests(draw: st.DrawFn, origin: str) -> Request:
    """A request to the API: mostly as the page sends it, sometimes not."""
    path = draw(api_paths())
    endpoint = path.split("?", 1)[0].removeprefix("/api/")
    natural = "POST" if endpoint in POSTS else "GET"
    method = natural if draw(st.integers(0, 9)) else draw(st.sampled_from(METHODS))
    if path.rstrip("/") == "/api/live" and method != "POST":
        path = "/api/live/frame.jpg"  # the event stream never ends: its frame instead
    headers: dict[str, str] = {}
    body: bytes | None = None
    if endpoint == "upload":
        if draw(st.integers(0, 6)):
            headers["X-Designrl"] = "1"
        else:
            headers["X-Designrl"] = draw(st.sampled_from(["0", "", "true", "1 "]))
        if draw(st.integers(0, 2)) == 0:  # a map the page would send, its name and settings
            name, body = draw(good_uploads())
            path += "?" + urllib.parse.urlencode({"name": name, "cell_size": "0.1"})
        else:
            suffix, data = draw(terrain_files())
            body = draw(st.one_of(st.just(data), raw_bodies()))
            query = draw(queries(endpoint))
            if "name=" in query and draw(st.booleans()):  # the name's suffix matches the data
                query = query.replace("name=", "name=map" + urllib.parse.quote(suffix) + "&x=", 1)
            path += query
    elif method not in ("GET", "HEAD", "OPTIONS", "TRACE") or draw(st.integers(0, 9)) == 0:
        headers["Content-Type"] = (
            "application/json"
            if draw(st.integers(0, 5))
            else draw(
                st.sampled_from(
                    ["text/plain", "application/json; charset=utf-8", "APPLICATION/JSON",
                     "", "multipart/form-data; boundary=x", "application/x-www-form-urlencoded",
                     "application/json, text/plain", "application/jsonx"]
                )
            )
        )  # fmt: skip
        kind = draw(st.integers(0, 5))
        if kind < 3:
            body = json.dumps(draw(good_bodies(endpoint))).encode()
        elif kind < 5:
            body = json.dumps(draw(json_bodies())).encode()  # NaN and Infinity included
        else:
            body = draw(raw_bodies())
        path += draw(queries(endpoint))
    else:
        path += draw(queries(endpoint))
    kind = draw(st.integers(0, 9))
    if kind < 2:
        headers["Origin"] = origin
    elif kind == 2:
        headers["Origin"] = draw(st.sampled_from(["http://evil.example", "null", "", origin + "x"]))
    if draw(st.integers(0, 9)) == 0:
        headers["Sec-Fetch-Site"] = draw(st.sampled_from(["same-origin", "cross-site", "none"]))
    return Request(method, path, body, headers)


def _error_of(answer: Answer) -> str | None:
    try:
        payload: Any = json.loads(answer.body)
    except ValueError:
        return None
    error = payload.get("error") if isinstance(payload, dict) else None
    return error if isinstance(error, str) and error.strip() else None


def check_request(app: Explorer, request: Request) -> None:
    """Below 500; a 4xx names its problem in JSON; a 2xx from the API is strict JSON; the
    app answers its health check afterwards, whatever happened."""
    with TALLY.trying("explorer http", EXPLORER_OPEN):
        try:
            answer = send(app, request)
            endpoint = request.path.split("?", 1)[0].removeprefix("/api/")
            shown = endpoint if endpoint in API_PATHS else "other"
            TALLY.outcome("explorer http", f"{shown} {answer.status}")
            assert answer.status < 500, (answer.status, answer.body[:500])
            api = request.path.startswith("/api/")
            if 300 <= answer.status < 400:
                assert answer.headers.get("location"), answer
            elif answer.status >= 400 and request.method != "HEAD" and _error_of(answer) is None:
                if answer.status in (404, 405):  # Starlette's own answers: the known finding
                    raise PlainErrorBodyError(f"{answer.status} {answer.body[:200]!r}")
                raise AssertionError(f"{answer.status} without a JSON error: {answer.body[:200]!r}")
            elif (
                api
                and request.method != "HEAD"
                and "json" in answer.headers.get("content-type", "")
            ):
                _strict_json(answer.body)
        finally:
            health = send(app, Request("GET", "/api/health", None, {}))
            assert health.status == 200, (health.status, health.body[:500])
            assert json.loads(health.body)["ok"] is True


def _strict_json(data: bytes) -> Any:
    def refuse(name: str) -> Any:
        raise ValueError(f"{name} is not JSON")

    return json.loads(data, parse_constant=refuse)


@sample(150)
@given(st.data())
def test_generated_requests(app: Explorer, data: st.DataObject) -> None:
    check_request(app, data.draw(requests(_origin(app)), label="request"))


@long_run
@sample(6000)
@given(st.data())
def test_long_generated_requests(app: Explorer, data: st.DataObject) -> None:
    check_request(app, data.draw(requests(_origin(app)), label="request"))


@pytest.mark.parametrize(
    ("method", "path"),
    [("GET", "/api/no-such-endpoint"), ("GET", "/api/select"), ("DELETE", "/api/health")],
    ids=["unknown-path", "get-on-post", "wrong-method"],
)
def test_unrouted_api_requests_answer_json_errors(app: Explorer, method: str, path: str) -> None:
    """Found by test_generated_requests: a path under /api/ with no route (404) or a route
    asked with another method (405) was answered by Starlette in plain text; it now gets
    the JSON ``{"error": ...}`` every other refusal of the API carries."""
    answer = send(app, Request(method, path, None, {}))
    assert answer.status in (404, 405)
    assert _error_of(answer) is not None, answer.body[:200]


def test_the_requests_reach_the_handlers(app: Explorer) -> None:
    """The generated headers are the page's, so a plain good request gets through them."""
    body = json.dumps({"height": 0.05, "density": 2.0, "seed": 0, "release": False}).encode()
    headers = {"Content-Type": "application/json", "Origin": _origin(app)}
    answer = send(app, Request("POST", "/api/select", body, headers))
    assert answer.status == 200, answer.body[:500]
    assert _strict_json(answer.body)["designs"]
