"""`scenario fetch` against a loopback Overpass stand-in that serves a real extract.

All traffic goes to 127.0.0.1; every server thread is shut down in the fixture's teardown, and
backoff sleeps are recorded instead of waited.
"""

import datetime
import hashlib
import http.server
import json
import socket
import threading
import urllib.parse
import urllib.request
from pathlib import Path

import pytest
import yaml

from taichi_ads.errors import ScenarioError
from taichi_ads.scenario import fetch

BBOX = (32.8548, -117.2361, 32.8764, -117.2052)  # University Town Center, as in san_diego_utc.osm
RUNTIME_ERROR = (
    b'<?xml version="1.0" encoding="UTF-8"?>\n<osm version="0.6" generator="Overpass API">\n'
    b'<remark> runtime error: Query timed out in "query" at line 1 after 121 seconds. </remark>\n'
    b"</osm>\n"
)


class Overpass(http.server.HTTPServer):
    """Answers POSTs by a plan of replies (the last one repeats) and records each request."""

    def __init__(self, extract: bytes, plan: list):
        super().__init__(("127.0.0.1", 0), _Handler)
        self.extract, self.plan, self.requests = extract, list(plan), []
        self.lock = threading.Lock()

    @property
    def endpoint(self) -> str:
        return f"http://127.0.0.1:{self.server_address[1]}/api/interpreter"

    def next_reply(self):
        with self.lock:
            return self.plan.pop(0) if len(self.plan) > 1 else self.plan[0]


class _Handler(http.server.BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.0"  # one request per connection: a short body ends at the close

    def log_message(self, *args):
        pass

    def do_POST(self):
        body = self.rfile.read(int(self.headers.get("Content-Length", 0)))
        server = self.server
        with server.lock:
            server.requests.append({"path": self.path, "headers": dict(self.headers), "body": body})
        reply = server.next_reply()
        data, length, status, extra = server.extract, None, 200, {}
        if reply == "ok":
            pass
        elif reply == "short":  # Content-Length promises the whole extract, half of it arrives
            length, data = len(data), data[: len(data) // 2]
        elif reply == "cut":  # a consistent Content-Length, but the XML stops mid-way
            data = data[: len(data) // 2]
        elif reply == "runtime_error":
            data = RUNTIME_ERROR
        elif reply == "html":
            data = b"<html><body>rate limited</body></html>"
        else:  # (status, headers)
            status, extra = reply
            data = f"<html><body><p>Error {status}: try later</p></body></html>".encode()
        self.send_response(status)
        self.send_header("Content-Type", "application/osm3s+xml" if status == 200 else "text/html")
        self.send_header("Content-Length", str(length if length is not None else len(data)))
        for key, value in extra.items():
            self.send_header(key, value)
        self.end_headers()
        self.wfile.write(data)


@pytest.fixture
def extract(shared_osm_dir) -> bytes:
    return (shared_osm_dir / "san_diego_utc.osm").read_bytes()


@pytest.fixture
def serve(extract):
    """serve(plan) -> a running Overpass stand-in; all are shut down and joined at teardown."""
    started = []

    def start(plan):
        server = Overpass(extract, plan)
        thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
        thread.start()
        started.append((server, thread))
        return server

    yield start
    for server, thread in started:
        server.shutdown()
        server.server_close()
        thread.join(timeout=5)
        assert not thread.is_alive()


@pytest.fixture
def sleeps():
    return []


@pytest.fixture
def get(sleeps):
    """fetch_bbox with a proxy-free opener, a short timeout and recorded sleeps."""
    opener = urllib.request.build_opener(urllib.request.ProxyHandler({}))

    def run(endpoint, dest, **kw):
        kw.setdefault("retries", 3)
        return fetch.fetch_bbox(
            BBOX, dest, endpoint=endpoint, backoff_s=0.5, timeout_s=10, opener=opener, sleep=sleeps.append, **kw
        )

    return run


def closed_port_endpoint() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return f"http://127.0.0.1:{port}/api/interpreter"


def assert_no_leftovers(folder: Path, allowed=()):
    assert sorted(p.name for p in folder.iterdir()) == sorted(allowed)


def test_fetch_writes_exact_bytes_and_sidecar(serve, get, extract, tmp_path):
    server = serve(["ok"])
    dest = tmp_path / "cache" / "utc.osm"
    info = get(server.endpoint, dest)
    assert dest.read_bytes() == extract
    side = json.loads(Path(str(dest) + ".json").read_text(encoding="utf-8"))
    assert side["query"] == fetch.overpass_query(*BBOX)
    assert side["endpoint"] == server.endpoint
    assert side["sha256"] == hashlib.sha256(extract).hexdigest()
    assert side["bytes"] == len(extract)
    assert side["bbox"] == dict(zip(("south", "west", "north", "east"), BBOX))
    date = datetime.datetime.fromisoformat(side["date_utc"])
    assert date.utcoffset() == datetime.timedelta(0)
    assert abs(datetime.datetime.now(datetime.timezone.utc) - date) < datetime.timedelta(hours=1)
    assert info["tries"] == 1 and info["path"] == str(dest) and info["sha256"] == side["sha256"]
    assert_no_leftovers(dest.parent, ["utc.osm", "utc.osm.json"])

    (request,) = server.requests
    assert request["path"] == "/api/interpreter"
    query = urllib.parse.parse_qs(request["body"].decode("ascii"))["data"][0]
    assert query == side["query"]
    assert ",".join(repr(v) for v in BBOX) in query
    assert 'way["highway"]' in query and 'way["building"]' in query and "[out:xml]" in query


def test_two_503s_then_success_after_three_tries_with_growing_backoff(serve, get, sleeps, extract, tmp_path):
    server = serve([(503, {}), (503, {}), "ok"])
    info = get(server.endpoint, tmp_path / "a.osm")
    assert info["tries"] == 3 and len(server.requests) == 3
    assert (tmp_path / "a.osm").read_bytes() == extract
    assert len(sleeps) == 2 and 0 < sleeps[0] < sleeps[1]


def test_retry_after_is_honoured_when_longer_than_backoff(serve, get, sleeps, tmp_path):
    server = serve([(429, {"Retry-After": "7"}), "ok"])
    assert get(server.endpoint, tmp_path / "a.osm")["tries"] == 2
    assert sleeps == [7.0]


def test_server_error_fails_naming_endpoint_status_and_tries(serve, get, tmp_path):
    server = serve([(500, {})])
    with pytest.raises(ScenarioError) as err:
        get(server.endpoint, tmp_path / "a.osm", retries=2)
    line = str(err.value)
    assert "\n" not in line
    assert server.endpoint in line and "HTTP 500" in line and "3 tries" in line
    assert len(server.requests) == 3
    assert_no_leftovers(tmp_path)


def test_client_error_is_not_retried(serve, get, sleeps, tmp_path):
    server = serve([(400, {})])
    with pytest.raises(ScenarioError, match=r"HTTP 400 .*Error 400: try later") as err:
        get(server.endpoint, tmp_path / "a.osm")
    assert "1 try" in str(err.value) and len(server.requests) == 1 and sleeps == []
    assert_no_leftovers(tmp_path)


@pytest.mark.parametrize("reply", ["short", "cut"])
def test_truncated_response_is_retried_then_fails(serve, get, sleeps, reply, tmp_path):
    server = serve([reply])
    with pytest.raises(ScenarioError, match="truncated after [0-9]+ bytes") as err:
        get(server.endpoint, tmp_path / "a.osm", retries=2)
    assert len(server.requests) == 3 and len(sleeps) == 2 and "3 tries" in str(err.value)
    assert_no_leftovers(tmp_path)


def test_truncated_then_complete_succeeds(serve, get, extract, tmp_path):
    server = serve(["cut", "ok"])
    assert get(server.endpoint, tmp_path / "a.osm")["tries"] == 2
    assert (tmp_path / "a.osm").read_bytes() == extract


@pytest.mark.parametrize("reply, words", [("runtime_error", "runtime error"), ("html", "not OSM XML")])
def test_error_documents_count_as_failures(serve, get, reply, words, tmp_path):
    server = serve([reply])
    with pytest.raises(ScenarioError, match=words):
        get(server.endpoint, tmp_path / "a.osm", retries=1)
    assert len(server.requests) == 2
    assert_no_leftovers(tmp_path)


def test_connection_refused_fails(get, sleeps, tmp_path):
    endpoint = closed_port_endpoint()
    with pytest.raises(ScenarioError, match="connection refused") as err:
        get(endpoint, tmp_path / "a.osm", retries=1)
    assert endpoint in str(err.value) and "2 tries" in str(err.value) and len(sleeps) == 1
    assert_no_leftovers(tmp_path)


def test_failed_fetch_keeps_existing_good_file(serve, get, extract, tmp_path):
    dest = tmp_path / "a.osm"
    get(serve(["ok"]).endpoint, dest)
    sidecar = Path(str(dest) + ".json").read_bytes()
    for plan in ([(502, {})], ["cut"], ["short"]):
        with pytest.raises(ScenarioError):
            get(serve(plan).endpoint, dest, retries=1)
        assert dest.read_bytes() == extract
        assert Path(str(dest) + ".json").read_bytes() == sidecar
    assert_no_leftovers(tmp_path, ["a.osm", "a.osm.json"])


@pytest.mark.parametrize(
    "text",
    [
        "",
        "1,2,3",
        "1,2,3,4,5",
        "a,b,c,d",
        "32.9,-117.2,32.8,-117.1",
        "32.8,-117.1,32.9,-117.2",
        "95,0,96,0.1",
        "0,190,0.1,191",
        "30,-118,31,-117",
        "nan,0,1,1",
        "1,,2,3",
    ],
)
def test_bad_bbox_strings_name_the_option(text):
    with pytest.raises(ScenarioError) as err:
        fetch.parse_bbox(text)
    assert err.value.key == "--bbox" and "--bbox" in str(err.value) and "\n" not in str(err.value)


def test_bbox_is_checked_before_any_request(tmp_path):
    with pytest.raises(ScenarioError, match="--bbox"):
        fetch.fetch_bbox((1, 2, 0, 3), tmp_path / "a.osm", endpoint=closed_port_endpoint(), sleep=pytest.fail)
    assert_no_leftovers(tmp_path)


@pytest.mark.parametrize("endpoint", ["", "overpass-api.de/api/interpreter", "ftp://127.0.0.1/x", "http://"])
def test_bad_endpoint_is_refused_before_any_request(endpoint, tmp_path):
    with pytest.raises(ScenarioError) as err:
        fetch.fetch_bbox(BBOX, tmp_path / "a.osm", endpoint=endpoint, sleep=pytest.fail)
    assert err.value.key == "--endpoint"
    assert_no_leftovers(tmp_path)


def test_parse_bbox_reads_south_west_north_east():
    assert fetch.parse_bbox(" 34.140, -118.158 ,34.152,-118.140") == (34.14, -118.158, 34.152, -118.14)


def test_scenario_file_names_the_extract_with_auto_spawn_and_explore(tmp_path):
    path = fetch.write_scenario_file("old_town", tmp_path / "old_town.osm", tmp_path, bbox=BBOX)
    assert path == tmp_path / "old_town.yaml"
    spec = yaml.safe_load(path.read_text(encoding="utf-8"))
    assert spec["name"] == "old_town" and spec["kind"] == "osm" and spec["source"] == "old_town.osm"
    assert spec["spawn"] == "auto" and spec["route"] == "explore" and spec["waypoint_spacing_m"] == 10
    assert spec["credits"] == "© OpenStreetMap contributors"
    assert spec["bbox"] == dict(zip(("south", "west", "north", "east"), BBOX))
    assert "bbox" not in yaml.safe_load(fetch.write_scenario_file("x", "x.osm", tmp_path).read_text("utf-8"))
    assert_no_leftovers(tmp_path, ["old_town.yaml", "x.yaml"])


@pytest.mark.parametrize("name", ["", "../evil", "a b", "town.yaml"])
def test_bad_scenario_name_is_refused(name, tmp_path):
    with pytest.raises(ScenarioError) as err:
        fetch.write_scenario_file(name, "x.osm", tmp_path)
    assert err.value.key == "--name"
    assert_no_leftovers(tmp_path)
