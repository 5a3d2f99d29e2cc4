"""Downloading an OSM extract for a bbox from an Overpass API endpoint, safely.

Owns the Overpass query, the download with retries and backoff, the check that a response is a complete
OSM XML document, and the atomic writes of the extract, its sidecar (query, endpoint, date, sha256) and
a scenario file for a fetched place. A failed download never leaves a file behind and never replaces a
good one. Imports `errors`, `atomic` (whole-file writes) and the standard library (plus yaml).
"""

from __future__ import annotations

import datetime
import hashlib
import http.client
import json
import math
import os
import re
import socket
import tempfile
import time
import urllib.error
import urllib.parse
import urllib.request
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

from .. import __version__
from ..errors import ScenarioError
from ..atomic import write_atomic

DEFAULT_ENDPOINT = "https://overpass-api.de/api/interpreter"  # public; never contacted by the tests
MAX_BBOX_AREA_DEG2 = 0.25  # largest bbox [square degrees]: about 50 x 50 km, already a big download
OSM_CREDITS = "© OpenStreetMap contributors"
CHUNK_BYTES = 1 << 16
MAX_RETRY_AFTER_S = 120.0  # a server's Retry-After is honoured up to this [s]

BBOX_HELP = "SOUTH,WEST,NORTH,EAST in degrees, south < north, west < east, lat in [-90, 90], lon in [-180, 180]"


class _TryFailed(Exception):
    """One try went wrong; `retry` says whether another try could help."""

    def __init__(self, what: str, retry: bool = True, retry_after_s: float | None = None):
        super().__init__(what)
        self.what = what
        self.retry = retry
        self.retry_after_s = retry_after_s


def check_bbox(bbox) -> tuple[float, float, float, float]:
    """(south, west, north, east) as floats, or a ScenarioError naming --bbox and what is allowed."""
    try:
        south, west, north, east = (float(v) for v in bbox)
    except (TypeError, ValueError):
        raise ScenarioError(f"needs four numbers {BBOX_HELP}; got {bbox!r}", key="--bbox") from None
    if not all(math.isfinite(v) for v in (south, west, north, east)):
        raise ScenarioError(f"needs finite numbers, {BBOX_HELP}", key="--bbox")
    if not (-90.0 <= south <= 90.0 and -90.0 <= north <= 90.0):
        raise ScenarioError(f"latitudes {south}, {north} out of [-90, 90]; expected {BBOX_HELP}", key="--bbox")
    if not (-180.0 <= west <= 180.0 and -180.0 <= east <= 180.0):
        raise ScenarioError(f"longitudes {west}, {east} out of [-180, 180]; expected {BBOX_HELP}", key="--bbox")
    if not south < north:
        raise ScenarioError(f"south {south} must be less than north {north}; expected {BBOX_HELP}", key="--bbox")
    if not west < east:
        raise ScenarioError(f"west {west} must be less than east {east}; expected {BBOX_HELP}", key="--bbox")
    area = (north - south) * (east - west)
    if area > MAX_BBOX_AREA_DEG2:
        raise ScenarioError(
            f"covers {area:.3g} square degrees; at most {MAX_BBOX_AREA_DEG2} allowed (a city district is about 0.0002)",
            key="--bbox",
        )
    return south, west, north, east


def check_endpoint(endpoint: str) -> str:
    """An http(s) URL with a host, or a ScenarioError naming --endpoint."""
    parts = urllib.parse.urlsplit(str(endpoint))
    if parts.scheme not in ("http", "https") or not parts.hostname:
        raise ScenarioError(
            f"{endpoint!r} is not an http:// or https:// URL of an Overpass interpreter (default {DEFAULT_ENDPOINT})",
            key="--endpoint",
        )
    return str(endpoint)


def parse_bbox(text: str) -> tuple[float, float, float, float]:
    """'SOUTH,WEST,NORTH,EAST' (commas, optional spaces) -> a checked (south, west, north, east)."""
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) != 4 or not all(parts):
        raise ScenarioError(f"expected {BBOX_HELP}; got {text!r}", key="--bbox")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ScenarioError(f"expected four numbers {BBOX_HELP}; got {text!r}", key="--bbox") from None
    return check_bbox(values)


def overpass_query(south: float, west: float, north: float, east: float) -> str:
    """Overpass QL for highway and building ways in the bbox, with their nodes, as OSM XML."""
    box = ",".join(repr(float(v)) for v in (south, west, north, east))
    return f'[out:xml][timeout:120];(way["highway"]({box});way["building"]({box}););(._;>;);out body;'


def _one_line(text: str, limit: int = 160) -> str:
    text = " ".join(re.sub(r"<[^>]*>", " ", text).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _retry_after(headers) -> float | None:
    try:
        value = float(headers.get("Retry-After", ""))
    except (TypeError, ValueError):
        return None
    return min(max(value, 0.0), MAX_RETRY_AFTER_S)


def _stream_osm(response, out, digest) -> int:
    """Copy the response to `out` while parsing it; the byte count, or _TryFailed.

    Parsing as the bytes arrive keeps memory flat and catches a body cut short (before </osm>),
    a body that is not OSM XML, and an Overpass error document (a <remark> with 'runtime error').
    """
    parser = ET.XMLPullParser(events=("start", "end"))
    expected = response.headers.get("Content-Length")
    n_bytes, root_tag, runtime_error = 0, None, None
    try:
        while True:
            chunk = response.read(CHUNK_BYTES)
            if not chunk:
                break
            out.write(chunk)
            digest.update(chunk)
            n_bytes += len(chunk)
            parser.feed(chunk)
            for event, elem in parser.read_events():
                if event == "start" and root_tag is None:
                    root_tag = elem.tag
                    if root_tag != "osm":
                        raise _TryFailed(f"response is not OSM XML (root element <{root_tag}>)")
                elif event == "end" and elem.tag == "remark" and "runtime error" in (elem.text or ""):
                    runtime_error = _one_line(elem.text)
                elif event == "end" and elem.tag in ("node", "way", "relation"):
                    elem.clear()  # keep memory flat on big extracts
    except http.client.IncompleteRead as e:
        raise _TryFailed(f"truncated after {n_bytes + len(e.partial)} bytes (connection closed early)") from None
    except ET.ParseError as e:
        raise _TryFailed(f"malformed OSM XML after {n_bytes} bytes ({e})") from None
    if expected is not None and expected.isdigit() and n_bytes < int(expected):
        raise _TryFailed(f"truncated after {n_bytes} bytes of {expected} (connection closed early)")
    try:
        parser.close()
    except ET.ParseError:
        raise _TryFailed(f"truncated after {n_bytes} bytes (XML ends before </osm>)") from None
    if root_tag is None:
        raise _TryFailed("empty response")
    if runtime_error:
        raise _TryFailed(f"Overpass error: {runtime_error}")
    return n_bytes


def _try_once(opener, request, timeout_s, out, digest) -> int:
    """One POST: the byte count written to `out`, or _TryFailed saying what went wrong."""
    try:
        with opener.open(request, timeout=timeout_s) as response:
            return _stream_osm(response, out, digest)
    except urllib.error.HTTPError as e:
        status = f"HTTP {e.code} {e.reason}"
        try:
            said = _one_line(e.read(4096).decode("utf-8", "replace"))
        except Exception:
            said = ""
        finally:
            e.close()
        if e.code == 429 or e.code >= 500:
            retry_after = _retry_after(e.headers)
            raise _TryFailed(status, retry=True, retry_after_s=retry_after) from None
        raise _TryFailed(status + (f" ({said})" if said else ""), retry=False) from None
    except urllib.error.URLError as e:
        reason = e.reason
        if isinstance(reason, ConnectionRefusedError):
            raise _TryFailed("connection refused") from None
        if isinstance(reason, (TimeoutError, socket.timeout)):
            raise _TryFailed(f"timed out after {timeout_s:g} s") from None
        if isinstance(reason, socket.gaierror):
            raise _TryFailed(f"cannot resolve the host ({reason.strerror or reason})") from None
        raise _TryFailed(f"cannot connect ({_one_line(str(reason))})") from None
    except (TimeoutError, socket.timeout):
        raise _TryFailed(f"timed out after {timeout_s:g} s") from None
    except ConnectionError as e:
        raise _TryFailed(f"connection lost ({e.__class__.__name__})") from None
    except http.client.HTTPException as e:
        raise _TryFailed(f"bad HTTP response ({e.__class__.__name__})") from None


def fetch_bbox(
    bbox,
    dest_path,
    *,
    endpoint: str = DEFAULT_ENDPOINT,
    retries: int = 4,
    backoff_s: float = 2.0,
    timeout_s: float = 180,
    opener=None,
    sleep=time.sleep,
) -> dict:
    """Download the bbox's roads and buildings to `dest_path` (OSM XML) and `dest_path + '.json'`.

    `retries` is how many more tries follow a failed first one, waiting backoff_s, 2 backoff_s,
    4 backoff_s, ... between them (or the server's Retry-After when longer). Connection errors,
    HTTP 429/5xx and truncated, malformed or Overpass-error responses are retried; other HTTP
    errors are not. `opener` is a urllib OpenerDirector (default: urllib.request.build_opener()),
    `sleep` a stand-in for time.sleep in tests. The sidecar's contents are returned, with `path`
    and `tries` added. A failure raises ScenarioError and leaves any existing file untouched.
    """
    south, west, north, east = check_bbox(bbox)
    check_endpoint(endpoint)
    dest = Path(dest_path)
    query = overpass_query(south, west, north, east)
    body = urllib.parse.urlencode({"data": query}).encode("ascii")
    headers = {
        "Content-Type": "application/x-www-form-urlencoded",
        "User-Agent": f"taichi-ads/{__version__} (OSM scenario download)",
    }
    opener = opener or urllib.request.build_opener()
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ScenarioError(f"cannot create the folder for the download ({e.strerror})", file=str(dest)) from None

    n_tries = max(int(retries), 0) + 1
    for attempt in range(1, n_tries + 1):
        request = urllib.request.Request(endpoint, data=body, headers=headers, method="POST")
        digest = hashlib.sha256()
        try:
            fd, tmp = tempfile.mkstemp(dir=dest.parent, prefix=f".{dest.name}.", suffix=".part")
        except OSError as e:
            raise ScenarioError(f"cannot write the download ({e.strerror})", file=str(dest)) from None
        try:
            with os.fdopen(fd, "wb") as out:
                n_bytes = _try_once(opener, request, timeout_s, out, digest)
            os.replace(tmp, dest)
        except _TryFailed as failed:
            Path(tmp).unlink(missing_ok=True)
            if not failed.retry or attempt == n_tries:
                tries = f"{attempt} {'try' if attempt == 1 else 'tries'}"
                raise ScenarioError(f"download from {endpoint} failed after {tries}: {failed.what}") from None
            delay = backoff_s * 2 ** (attempt - 1)
            sleep(max(delay, failed.retry_after_s or 0.0))
            continue
        except OSError as e:
            Path(tmp).unlink(missing_ok=True)
            raise ScenarioError(f"cannot write the download ({e.strerror})", file=str(dest)) from None
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        break

    meta = {
        "query": query,
        "endpoint": endpoint,
        "date_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "bbox": {"south": south, "west": west, "north": north, "east": east},
        "bytes": n_bytes,
        "sha256": digest.hexdigest(),
        "credits": OSM_CREDITS,
    }
    sidecar = Path(str(dest) + ".json")
    try:
        write_atomic(sidecar, json.dumps(meta, indent=2, ensure_ascii=False) + "\n")
    except OSError as e:
        raise ScenarioError(f"cannot write the download's record ({e.strerror})", file=str(sidecar)) from None
    return {**meta, "path": str(dest), "tries": attempt}


def check_scenario_name(name: str) -> None:
    """A name usable as NAME.yaml and NAME.osm in the cache (checked before anything is downloaded)."""
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", str(name)) or str(name).endswith((".yaml", ".yml")):
        raise ScenarioError(
            f"{name!r} is not a usable scenario name; allowed: letters, digits, "
            "'_', '-', '.', starting with a letter or digit",
            key="--name",
        )


def write_scenario_file(name: str, extract_path, dest_dir, *, bbox=None) -> Path:
    """Write DEST_DIR/NAME.yaml: a `kind: osm` scenario over a fetched extract in the same folder.

    Auto spawn and an explore route, because a place fetched by bbox has no hand-picked route.
    `bbox` (south, west, north, east), if given, is written as the crop box.
    """
    check_scenario_name(name)
    spec = {"name": str(name), "kind": "osm", "source": Path(extract_path).name}
    if bbox is not None:
        south, west, north, east = check_bbox(bbox)
        spec["bbox"] = {"south": south, "west": west, "north": north, "east": east}
    spec.update({"spawn": "auto", "route": "explore", "waypoint_spacing_m": 10, "credits": OSM_CREDITS})
    dest = Path(dest_dir) / f"{name}.yaml"
    header = (
        f'# taichi-ads scenario, kind "osm": written by `taichi-ads scenario fetch` for {name}.\n'
        "# Road data © OpenStreetMap contributors, ODbL 1.0 (https://www.openstreetmap.org/copyright).\n"
    )
    text = header + yaml.safe_dump(spec, sort_keys=False, allow_unicode=True)
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(dest, text)
    except OSError as e:
        raise ScenarioError(f"cannot write the scenario file ({e.strerror})", file=str(dest)) from None
    return dest
