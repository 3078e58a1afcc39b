"""ballbot.Client against a running ballbotd on the built-in simulator (iceoryx2): state,
commands answered with accepted or a reason, events, and a client killed mid-run that changes
nothing in the loop. Needs target/release/ballbotd (built by `cargo test --release`, which
scripts/test.sh runs first)."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import ballbot

ROOT = Path(__file__).resolve().parents[2]
DAEMON = ROOT / "target" / "release" / "ballbotd"

if not DAEMON.exists():
    if os.environ.get("CI"):
        raise RuntimeError(f"{DAEMON} missing: scripts/test.sh builds it before pytest")
    pytest.skip(f"{DAEMON} not built (cargo build --release --bin ballbotd)", allow_module_level=True)


def _config(tmp_path, prefix):
    text = (ROOT / "deploy" / "ballbotd.toml").read_text()
    # A loaded test machine makes late ticks: that is not the daemon's fault here.
    text = text.replace("overrun_streak = 10", "overrun_streak = 500")
    text = text.replace("stall_ms = 50.0", "stall_ms = 1000.0")
    text = text.replace('prefix = "ballbot"', f'prefix = "{prefix}"')
    path = tmp_path / "ballbotd.toml"
    path.write_text(text)
    return path


def _connect(prefix, daemon, timeout=30.0):
    end = time.monotonic() + timeout
    while True:
        try:
            c = ballbot.Client(prefix)
            if c.state() is not None or time.monotonic() > end:
                return c
        except ConnectionError:
            if time.monotonic() > end:
                raise
        assert daemon.poll() is None, daemon.stderr.read()
        time.sleep(0.05)


def _wait_state(client, predicate, timeout=20.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        s = client.state()
        if s is not None and predicate(s):
            return s
        time.sleep(0.01)
    raise AssertionError(f"state never satisfied the condition; last {client.state()}")


KILLED_CLIENT = """
import sys, time, ballbot
c = ballbot.Client(sys.argv[1])
print("connected", flush=True)
while True:
    c.state()
    c.send(request="balance", timeout=1.0)  # refused: the test's client holds the lock
    time.sleep(0.001)
"""


def test_a_client_reads_state_commands_and_a_killed_client_changes_nothing(tmp_path):
    prefix = f"ballbot-pytest/{os.getpid()}"
    log = tmp_path / "run.mcap"
    daemon = subprocess.Popen(
        [str(DAEMON), "--config", str(_config(tmp_path, prefix)), "--sim", "--duration", "8", "--log", str(log)],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        client = _connect(prefix, daemon)
        s = _wait_state(client, lambda s: s["mode"] == "balancing")
        assert s["arm_position"].shape == (14,) and s["ball"].dtype.name == "float64"
        assert s["ball_error"] < 0.05
        # Back to back, the second call finds nothing newer: it returns the last state, not None.
        first, second = client.state(), client.state()
        assert first is not None and second is not None and second["tick"] >= first["tick"]

        # Motion needs the operator lock; with it a target is accepted and becomes the
        # reference; bad ones come back with a reason.
        ok, reason = client.send(ball=(0.1, 0.0))
        assert not ok and "nobody holds it" in reason, reason
        assert client.lock() == (True, "")
        assert client.send(ball=(0.1, 0.0)) == (True, "")
        s = _wait_state(client, lambda s: abs(s["ball_ref"][0] - 0.1) < 1e-12)
        ok, reason = client.send(ball=(float("nan"), 0.0))
        assert not ok and "not finite" in reason
        ok, reason = client.send(ball=(9.0, 0.0))
        assert not ok and "5 m" in reason
        ok, reason = client.send(request="reset")
        assert not ok and "nothing is latched" in reason
        with pytest.raises(ValueError):
            client.send(request="dance")
        texts = [e["text"] for e in client.events()]
        assert any("transition -> balancing" in t for t in texts), texts
        assert any("bad-command" in t for t in texts), texts

        # A second client, busy reading and commanding (refused: it holds no lock), killed
        # without warning.
        victim = subprocess.Popen([sys.executable, "-c", KILLED_CLIENT, prefix], stdout=subprocess.PIPE, text=True)
        assert victim.stdout.readline().strip() == "connected"
        time.sleep(0.5)
        victim.send_signal(signal.SIGKILL)
        victim.wait(timeout=10)
        before = client.state()["tick"]
        # The daemon finds the dead client (it looks every second) and frees its resources.
        end, cleaned = time.monotonic() + 5.0, []
        while not cleaned and time.monotonic() < end:
            cleaned = [e["text"] for e in client.events() if e["kind"] == "clients"]
            time.sleep(0.05)
        assert cleaned and cleaned[0].startswith("clients: 1 dead cleaned up, 0 could not be"), cleaned
        time.sleep(0.6)
        after = _wait_state(client, lambda s: s["tick"] > before)
        assert after["tick"] - before > 250, (before, after["tick"])
        assert after["mode"] == "balancing"
        # A new client after the dead one: the daemon cleaned up, the services still open.
        again = ballbot.Client(prefix)
        assert _wait_state(again, lambda s: s["tick"] > after["tick"])["mode"] == "balancing"

        assert daemon.wait(timeout=30) == 0
    finally:
        if daemon.poll() is None:
            daemon.kill()
    err = daemon.stderr.read()
    assert "stopped in safe-stop" in err and "legs down: true" in err, err

    # The log: every tick in order, and only the requested mode changes (no fault reaction
    # came from the clients, dead or alive).
    mcap = pytest.importorskip("mcap.reader") if not os.environ.get("CI") else __import__("mcap.reader").reader
    import json

    ticks, causes = [], []
    with open(log, "rb") as f:
        for _, channel, message in mcap.make_reader(f).iter_messages(topics=["/sensors", "/events"]):
            m = json.loads(message.data)
            if channel.topic == "/sensors":
                ticks.append(m["tick"])
            else:
                causes += [e["cause"] for e in m["events"] if "cause" in e]
    assert ticks == list(range(len(ticks)))
    assert causes == ["request:balance", "transition-done", "request:stop", "hold-done"], causes


def _assert_foxglove_readable(path):
    """What Foxglove needs to decode and plot a channel: `json` messages under a `jsonschema`
    schema, every message valid against its channel's schema; the frame tree and the log lines
    as Foxglove's own protobuf messages, which decode."""
    ci = os.environ.get("CI")
    mcap = pytest.importorskip("mcap.reader") if not ci else __import__("mcap.reader").reader
    jsonschema = pytest.importorskip("jsonschema") if not ci else __import__("jsonschema")
    import json

    validators, counts = {}, {}
    with open(path, "rb") as f:
        for schema, channel, message in mcap.make_reader(f).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic in WELL_KNOWN:
                assert (channel.message_encoding, schema.encoding, schema.name) == ("protobuf", "protobuf", WELL_KNOWN[channel.topic])
                _decode(schema.name, message.data)
                continue
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema", channel.topic
            if channel.id not in validators:
                body = json.loads(schema.data)
                jsonschema.Draft202012Validator.check_schema(body)
                validators[channel.id] = jsonschema.Draft202012Validator(body)
            validators[channel.id].validate(json.loads(message.data))
    every_tick = ["/sensors", "/command", "/estimates", "/supervisor", "/timing"]
    assert counts.get("/config") == 1 and {counts.get(t) for t in every_tick} == {counts["/sensors"]}, counts
    assert counts.get("/inputs", 0) > 0 and counts.get("/events", 0) > 0, counts
    assert counts.get("/log") == sum(len(json.loads(m.data)["events"]) for m in _messages(path, "/events")), counts
    assert counts.get("/tf", 0) * 10 >= counts["/sensors"] - 10 and counts.get("/robot_description") == 1, counts


WELL_KNOWN = {"/tf": "foxglove.FrameTransforms", "/log": "foxglove.Log"}


def _decode(schema_name, data):
    if schema_name == "foxglove.FrameTransforms":
        from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

        assert len(FrameTransforms.FromString(data).transforms) > 0
    else:
        from foxglove_schemas_protobuf.Log_pb2 import Log

        assert Log.FromString(data).message


def _messages(path, topic):
    import mcap.reader

    with open(path, "rb") as f:
        return [m for _, c, m in mcap.reader.make_reader(f).iter_messages(topics=[topic])]


def _distance(a, b):
    return sum((x - y) ** 2 for x, y in zip(a, b)) ** 0.5


def test_an_end_effector_target_is_reached_and_a_bad_one_refused(tmp_path):
    prefix = f"ballbot-pytest-ee/{os.getpid()}"
    daemon = subprocess.Popen(
        [str(DAEMON), "--config", str(_config(tmp_path, prefix)), "--sim", "--duration", "10", "--log", str(tmp_path / "ee.mcap")],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        client = _connect(prefix, daemon)
        s = _wait_state(client, lambda s: s["mode"] == "balancing")
        assert client.lock() == (True, "")
        assert s["task_mode"] == (False, False)
        hand = s["hand_pose"][1]
        position, quaternion = tuple(hand[:3]), tuple(hand[3:])

        # Bad inputs are refused with the field named; the arm stays in joint control.
        ok, reason = client.send_ee("right", position, (0.0, 0.0, 0.0, 0.9), 2.0)
        assert not ok and "ee.orientation" in reason, reason
        ok, reason = client.send_ee("right", position, quaternion, -1.0)
        assert not ok and "ee.duration" in reason, reason
        with pytest.raises(ValueError):
            client.send_ee("middle", position, quaternion, 2.0)
        assert client.state()["task_mode"] == (False, False)

        # 0.15 m forward and 0.05 m up in 1.5 s, the orientation kept. From the straight
        # hanging arm the task law bends the elbow backward; 0.10 m up would need it past its
        # -30 deg limit, where the joint-limit safety check holds it (tests/daemon_ee_target.rs).
        goal = (position[0] + 0.15, position[1], position[2] + 0.05)
        assert client.send_ee("right", goal, quaternion, 1.5) == (True, "")
        start = client.state()["t"]
        # The core test measures 8 mm left after the move on this simulator; 3 cm allows the
        # IMU noise in the pose estimate and a loaded machine's late ticks.
        s = _wait_state(client, lambda s: s["t"] > start + 3.0)
        assert s["task_mode"] == (False, True)
        assert s["mode"] == "balancing"
        assert _distance(s["hand_pose"][1][:3], goal) < 0.03, (s["hand_pose"][1], goal)
        assert daemon.wait(timeout=30) == 0
        _assert_foxglove_readable(tmp_path / "ee.mcap")
    finally:
        if daemon.poll() is None:
            daemon.kill()


FAKEDRIVER = ROOT / "target" / "release" / "ballbot-fakedriver"
BALLBOT = ROOT / "target" / "release" / "ballbot"


def _free_port():
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.skipif(not FAKEDRIVER.exists(), reason="ballbot-fakedriver not built")
def test_over_udp_the_state_carries_every_boards_counters(tmp_path):
    prefix = f"ballbot-pytest/{os.getpid()}-udp"
    path = _config(tmp_path, prefix)
    text = path.read_text().replace('kind = "sim"', 'kind = "udp"')
    text = text.replace('bind = "127.0.0.1:47000"', f'bind = "127.0.0.1:{_free_port()}"')
    for i in range(15):
        text = text.replace(f'address = "127.0.0.1:{47100 + i}"', f'address = "127.0.0.1:{_free_port()}"')
    path.write_text(text)
    # The robot's config authenticates the link with link.key beside it (PROTOCOL.md v3).
    key = tmp_path / "link.key"
    subprocess.run([str(BALLBOT), "link", "keygen", str(key)], check=True, stdout=subprocess.DEVNULL)
    assert key.stat().st_mode & 0o777 == 0o600
    driver = subprocess.Popen([str(FAKEDRIVER), "--config", str(path), "--loss", "0.05", "--duration", "30"], stderr=subprocess.DEVNULL)
    daemon = subprocess.Popen([str(DAEMON), "--config", str(path), "--duration", "4"], stderr=subprocess.PIPE, text=True)
    try:
        client = _connect(prefix, daemon)
        s = _wait_state(client, lambda s: s["mode"] == "balancing" and min(s["driver_lost"], default=0) > 0)
        # 15 boards, each losing its own frames; the total is their sum.
        assert len(s["driver_lost"]) == 15 and len(s["driver_rejected"]) == 15
        assert s["lost"] == sum(s["driver_lost"]) and s["driver_rejected"] == [0] * 15
        assert daemon.wait(timeout=30) == 0
    finally:
        for p in (daemon, driver):
            if p.poll() is None:
                p.kill()
                p.wait()


def test_on_the_simulator_there_are_no_boards(tmp_path):
    prefix = f"ballbot-pytest/{os.getpid()}-sim"
    daemon = subprocess.Popen([str(DAEMON), "--config", str(_config(tmp_path, prefix)), "--sim", "--duration", "1"], stderr=subprocess.PIPE, text=True)
    try:
        s = _wait_state(_connect(prefix, daemon), lambda s: True)
        assert s["driver_lost"] == [] and s["driver_rejected"] == []
    finally:
        daemon.wait(timeout=30)


def test_the_operator_lock_admits_its_holder_and_any_client_e_stops(tmp_path):
    prefix = f"ballbot-pytest-lock/{os.getpid()}"
    daemon = subprocess.Popen(
        [str(DAEMON), "--config", str(_config(tmp_path, prefix)), "--sim", "--duration", "6"],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        a = _connect(prefix, daemon)
        assert a.name == f"python-{os.getpid()}"
        b = ballbot.Client(prefix, name="operator-b")
        assert b.name == "operator-b"
        for bad in ("", "x" * 33, "a\nb"):
            with pytest.raises(ValueError):
                ballbot.Client(prefix, name=bad)
        _wait_state(a, lambda s: s["mode"] == "balancing")

        # A holds the lock: B's motion is refused naming A, B cannot unlock it.
        assert a.lock() == (True, "")
        held = (False, f"refused: the operator lock is held by {a.name}")
        assert b.lock() == held
        assert b.send(ball=(0.2, 0.0)) == held
        assert b.send(request="balance") == held
        assert b.unlock() == (False, f"unlock refused: the operator lock is held by {a.name}")
        assert a.send(ball=(0.1, 0.0)) == (True, "")
        # A gives it back; B takes it; A, now without it, still e-stops the robot.
        assert a.unlock() == (True, "")
        assert b.lock() == (True, "")
        assert a.send(ball=(0.0, 0.0)) == (False, "refused: the operator lock is held by operator-b")
        assert a.send(request="estop") == (True, "")
        assert _wait_state(b, lambda s: s["mode"] == "e-stop")["mode"] == "e-stop"
        texts = [e["text"] for e in b.events() if e["kind"] == "authority"]
        assert f"lock: taken by {a.name}" in texts and "lock: taken by operator-b" in texts, texts
        assert f"e-stop from {a.name}" in texts, texts
        assert any(t.startswith("operator-b target: refused") for t in texts), texts
        assert daemon.wait(timeout=30) == 4  # exit_code::ESTOP
    finally:
        if daemon.poll() is None:
            daemon.kill()
