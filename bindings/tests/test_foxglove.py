"""The daemon's live view against a real WebSocket client (the `websockets` package speaking the
Foxglove SDK's protocol, `foxglove.sdk.v1`): the channels are the MCAP log's, the frame tree on
/tf is the forward kinematics of the logged configuration to 1e-9, at 50 Hz or more, the URDF
is on /robot_description, events are `foxglove.Log` lines, and a client that subscribes to
everything and then reads nothing leaves the control loop's tick jitter as it was. Needs
target/release/ballbotd (built by `cargo test --release`, which scripts/test.sh runs first)."""

import asyncio
import json
import os
import re
import struct
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import script

import ballbot

ROOT = Path(__file__).resolve().parents[2]
DAEMON = ROOT / "target" / "release" / "ballbotd"
CI = bool(os.environ.get("CI"))

if not DAEMON.exists():
    if CI:
        raise RuntimeError(f"{DAEMON} missing: scripts/test.sh builds it before pytest")
    pytest.skip(f"{DAEMON} not built (cargo build --release --bin ballbotd)", allow_module_level=True)

websockets = __import__("websockets") if CI else pytest.importorskip("websockets")
mcap_reader = __import__("mcap.reader").reader if CI else pytest.importorskip("mcap.reader")
fox = __import__("foxglove_schemas_protobuf") if CI else pytest.importorskip("foxglove_schemas_protobuf")
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms  # noqa: E402
from foxglove_schemas_protobuf.Log_pb2 import Log  # noqa: E402

snapshot = script("live_view_snapshot")
SUBPROTOCOL = snapshot.SUBPROTOCOL
SUMMARY = re.compile(r"jitter mean ([\d.]+) us p99 (\d+) us max (\d+) us; overruns (\d+)")


def _layer(tmp_path):
    """No iceoryx2 services (each test daemon would need its own prefix) and a loaded test
    machine's late ticks tolerated: the live view, not the machine, is under test."""
    path = tmp_path / "live.toml"
    path.write_text("[services]\nenabled = false\n\n[supervisor]\noverrun_streak = 500\nstall_ms = 1000.0\n")
    return path


def _start(tmp_path, seconds, log=None):
    args = [str(DAEMON), "--config", str(_layer(tmp_path)), "--sim", "--duration", str(seconds), "--foxglove", "127.0.0.1:0"]
    if log is not None:
        args += ["--log", str(log)]
    daemon = subprocess.Popen(args, stderr=subprocess.PIPE, text=True)
    lines = []
    for line in daemon.stderr:
        lines.append(line)
        m = re.search(r"Foxglove live view on ws://([\d.]+):(\d+)", line)
        if m:
            return daemon, f"ws://{m.group(1)}:{m.group(2)}", lines
    raise AssertionError("the daemon never said where the live view is:\n" + "".join(lines))


def _finish(daemon, lines):
    _, rest = daemon.communicate(timeout=60)
    text = "".join(lines) + rest
    assert daemon.returncode == 0, text
    m = SUMMARY.search(text)
    assert m, text
    return {"mean_us": float(m.group(1)), "p99_us": int(m.group(2)), "max_us": int(m.group(3)), "overruns": int(m.group(4))}, text


async def _advertised(ws, topics):
    """The channels the server advertises, by topic, once all of `topics` are."""
    channels = {}
    while not set(topics) <= set(channels):
        msg = await asyncio.wait_for(ws.recv(), 10)
        if isinstance(msg, str):
            m = json.loads(msg)
            if m.get("op") == "advertise":
                channels.update({c["topic"]: c for c in m["channels"]})
    return channels


async def _subscribe(ws, channels):
    subs = [{"id": i, "channelId": c["id"]} for i, c in enumerate(channels.values())]
    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
    return {s["id"]: topic for s, topic in zip(subs, channels)}


TOPICS = ["/config", "/sensors", "/command", "/estimates", "/supervisor", "/timing", "/tf", "/log", "/robot_description"]


async def _read(url, seconds):
    """Every message of every channel for `seconds`: topic -> [(log_time, bytes)]."""
    got = {}
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None) as ws:
        assert ws.subprotocol == SUBPROTOCOL
        channels = await _advertised(ws, TOPICS)
        by_sub = await _subscribe(ws, channels)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                msg = await asyncio.wait_for(ws.recv(), max(0.01, end - time.monotonic()))
            except (asyncio.TimeoutError, websockets.ConnectionClosed):
                break
            if isinstance(msg, bytes) and msg[0] == 1:
                sub, log_time = struct.unpack_from("<IQ", msg, 1)
                got.setdefault(by_sub[sub], []).append((log_time, msg[13:]))
    return channels, got


async def _read_then_stall(url, seconds):
    """Subscribe to everything, then read nothing for `seconds` (the socket's buffers fill)."""
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None, max_queue=1) as ws:
        channels = await _advertised(ws, TOPICS)
        await _subscribe(ws, channels)
        await asyncio.sleep(seconds)


def test_the_live_view_serves_the_logs_channels_and_the_frame_tree_of_the_forward_kinematics(tmp_path):
    log = tmp_path / "live.mcap"
    daemon, url, lines = _start(tmp_path, 8.0, log)
    before = time.time_ns()
    channels, got = asyncio.run(_read(url, 9.0))
    _finish(daemon, lines)

    # The same channels as the MCAP log: topic, encodings and schema.
    with open(log, "rb") as f:
        summary = mcap_reader.make_reader(f).get_summary()
    logged = {c.topic: (c.message_encoding, summary.schemas[c.schema_id].name) for c in summary.channels.values()}
    assert {t: (c["encoding"], c["schemaName"]) for t, c in channels.items()} == logged
    for topic in ["/sensors", "/estimates", "/tf", "/robot_description", "/config", "/log"]:
        assert got.get(topic), (topic, {t: len(m) for t, m in got.items()})

    # Log times are the wall clock's.
    first = min(t for msgs in got.values() for t, _ in msgs)
    assert abs(first - before) < 30e9, (first, before)

    # 50 Hz or more: every 10th tick at 500 Hz.
    times = np.array([t for t, _ in got["/tf"]], dtype=np.int64)
    assert len(times) > 100 and np.median(np.diff(times)) <= 20.0e6 * 1.02, np.diff(times)[:20]

    # The URDF the frames are named after.
    urdf = json.loads(got["/robot_description"][0][1])["data"]
    model = ballbot.Model.from_urdf_string(urdf)
    names = set(model.frame_names)

    # The frame tree against the forward kinematics of the tick's logged configuration.
    sensors = {t: json.loads(b) for t, b in got["/sensors"]}
    estimates = {t: json.loads(b) for t, b in got["/estimates"]}
    checked, worst = 0, 0.0
    for t, body in got["/tf"]:
        if t not in sensors or t not in estimates:
            continue
        s, e = sensors[t], estimates[t]
        q = np.array(e["ball"] + s["lean"] + [s["yaw"]] + s["arm_position"])
        tf = FrameTransforms.FromString(body)
        assert tf.transforms[0].timestamp.seconds * 10**9 + tf.transforms[0].timestamp.nanos == t
        world = snapshot.world_poses(tf)
        links = [n for n in world if n != "world"]
        assert len(links) == len(tf.transforms) and set(links) <= names
        for name in links:
            worst = max(worst, float(np.abs(world[name] - model.frame_pose(q, name)).max()))
        checked += 1
    assert checked > 50, checked
    assert worst < 1e-9, worst

    # Events as Foxglove log lines: the stop at the end of --duration.
    lines_ = [Log.FromString(b) for _, b in got["/log"]]
    assert any("request:stop" in line.message and line.name == "ballbotd" for line in lines_), [x.message for x in lines_]


def _jitter(tmp_path, client):
    daemon, url, lines = _start(tmp_path, 6.0)
    if client is not None:
        asyncio.run(client(url, 6.5))
    stats, text = _finish(daemon, lines)
    return stats


def test_a_client_that_reads_nothing_leaves_the_tick_jitter_unchanged(tmp_path):
    """Three paced 6 s runs: no client, a client reading everything, a client that subscribes
    to everything and reads nothing. The loop only pushes to its ring: none delays a tick."""
    runs = {
        "no client": _jitter(tmp_path, None),
        "reading client": _jitter(tmp_path, lambda url, s: _read(url, s)),
        "client reading nothing": _jitter(tmp_path, _read_then_stall),
        "no client again": _jitter(tmp_path, None),
    }
    print("\ntick jitter (us):", json.dumps(runs, indent=1))
    base = max(runs["no client"]["p99_us"], runs["no client again"]["p99_us"])
    stalled = runs["client reading nothing"]
    # A loop held by the socket would miss ticks by the socket's timeouts (ms to s), not us.
    assert stalled["p99_us"] <= 2 * base + 300, runs
    assert stalled["max_us"] < 20_000, runs
