"""ballbot.Controller, the daemon's controller over a plant of the caller's: closed loop with
ballbot.Sim it commands bit for bit what ballbotd commands on the same simulator and seed (read
from the daemon's own log), it balances, follows a target and obeys e-stop, the supervisor
judges lost frames, and bad sensors, configs and requests are refused naming what is wrong."""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import ballbot

ROOT = Path(__file__).resolve().parents[2]
DAEMON = ROOT / "target" / "release" / "ballbotd"
LEGS = {"keep": 0, "deploy": 1, "retract": 2}


def closed_loop(ctrl, sim, ticks, on_tick=None):
    """Step the controller on the simulator for `ticks` periods, as the daemon's SimTransport
    does: read the sensors, tick, apply the legs, then the torques for the period."""
    steps = round(ctrl.period / sim.dt)
    out = []
    for k in range(ticks):
        if on_tick is not None:
            on_tick(k)
        cmd = ctrl.step(sim.sensors, legs_deployed=sim.state.legs_deployed)
        if cmd.legs == "deploy" and not sim.state.legs_deployed:
            sim.deploy_legs()
        elif cmd.legs == "retract" and sim.state.legs_deployed:
            sim.retract_legs()
        for _ in range(steps):
            sim.step(cmd.u)
        out.append(cmd)
    return out


def plant(variant="7dof"):
    sim = ballbot.Sim(variant, seed=0)
    sim.deploy_legs()
    return sim


@pytest.mark.skipif(not DAEMON.exists(), reason="target/release/ballbotd not built")
def test_on_the_simulator_it_commands_bit_for_bit_what_the_daemon_logged(tmp_path):
    mcap = pytest.importorskip("mcap.reader")
    text = (ROOT / "deploy" / "ballbotd.toml").read_text()
    text = text.replace("overrun_streak = 10", "overrun_streak = 500").replace("stall_ms = 50.0", "stall_ms = 1000.0")
    text = text.replace('prefix = "ballbot"', f'prefix = "ballbot-pytest/{os.getpid()}-controller"')
    cfg = tmp_path / "ballbotd.toml"
    cfg.write_text(text)
    log = tmp_path / "run.mcap"
    subprocess.run([str(DAEMON), "--config", str(cfg), "--sim", "--duration", "2", "--log", str(log)], check=True, capture_output=True)
    logged = {}
    with open(log, "rb") as f:
        for _, channel, message in mcap.make_reader(f).iter_messages(topics=["/command"]):
            c = json.loads(message.data)
            logged[c["tick"]] = c
    ctrl = ballbot.Controller(cfg)
    ctrl.send(request="balance")  # balance_on_start: the daemon's tick 0 asks for it
    # The daemon asks to stop at the end of --duration; the ticks before it are compared.
    ticks = 900
    cmds = closed_loop(ctrl, plant(), ticks)
    for k, cmd in enumerate(cmds):
        c = logged[k]
        assert cmd.drive.tolist() == c["drive"] and cmd.yaw == c["yaw"], f"tick {k}"
        assert cmd.arm.tolist() == c["arm"][: ctrl.n_arm] and LEGS[cmd.legs] == c["legs"], f"tick {k}"
    assert cmds[-1].mode == "balancing"


def test_it_balances_follows_a_target_and_obeys_e_stop():
    ctrl = ballbot.Controller(variant="2dof")
    assert (ctrl.variant, ctrl.n_arm, ctrl.period, ctrl.mode) == ("2dof", 4, 0.002, "on-legs")
    sim = plant("2dof")
    ctrl.send(request="balance")
    closed_loop(ctrl, sim, 1500)
    assert ctrl.mode == "balancing"
    ctrl.send(ball=(0.4, -0.2))
    cmds = closed_loop(ctrl, sim, 3000)
    assert cmds[0].refused is None
    q = sim.state.q  # ball x, y, lean x, lean y, yaw, arms
    assert np.linalg.norm(q[:2] - [0.4, -0.2]) < 0.05, q[:2]
    assert np.abs(q[2:4]).max() < np.radians(3), q[2:4]
    ctrl.send(request="estop")
    cmd = closed_loop(ctrl, sim, 1)[0]
    assert cmd.mode == "e-stop" and not cmd.drive.any() and cmd.yaw == 0.0 and not cmd.arm.any()
    assert cmd.legs == "deploy"
    ctrl.send(ball=(0.0, 0.0))
    assert closed_loop(ctrl, sim, 1)[0].refused == "targets are accepted only while balancing"


def test_lost_frames_are_the_supervisors_and_bad_sensors_are_refused_naming_the_field():
    ctrl = ballbot.Controller(variant="2dof")
    sim = plant("2dof")
    ctrl.send(request="balance")
    closed_loop(ctrl, sim, 1200)
    assert ctrl.mode == "balancing"
    for _ in range(20):
        cmd = ctrl.step(None)
        assert not cmd.fresh
    assert cmd.mode == "safe-stop", "20 lost frames are driver silence"
    s = sim.sensors
    good = {k: getattr(s, k) for k in ("t", "lean", "yaw", "rate", "ball_angle", "arm_position", "arm_position_incremental", "arm_torque")}
    good["legs_deployed"] = False
    assert ctrl.step(good).tick > 0
    with pytest.raises(ValueError, match="sensors.lean has 3 values, expected 2"):
        ctrl.step({**good, "lean": np.zeros(3)})
    with pytest.raises(ValueError, match="sensors.arm_torque has 14 values, expected 4"):
        ctrl.step({**good, "arm_torque": np.zeros(14)})
    with pytest.raises(ValueError, match="no `rate`"):
        ctrl.step({k: v for k, v in good.items() if k != "rate"})
    with pytest.raises(TypeError, match="float64"):
        ctrl.step({**good, "lean": "level"})
    with pytest.raises(ValueError, match="unknown request"):
        ctrl.send(request="jump")
    with pytest.raises(ValueError, match="unknown hand"):
        ctrl.send_ee("middle", (0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0), 2.0)


def test_configs_and_overrides_are_validated_as_the_daemon_validates_them(tmp_path):
    ctrl = ballbot.Controller(overrides={"supervisor.lean_limit_deg": 6.0, "control.rate_hz": 250.0})
    assert ctrl.period == pytest.approx(0.004)
    with pytest.raises(ValueError, match="lean_limit_deg"):
        ballbot.Controller(overrides={"supervisor.lean_limit_deg": 80.0})
    with pytest.raises(ValueError, match="lean_limit"):
        ballbot.Controller(overrides={"supervisor.lean_limit": 6.0})
    with pytest.raises(ValueError, match="variant"):
        ballbot.Controller(variant="3dof")
    with pytest.raises(ValueError, match="cannot read config"):
        ballbot.Controller(tmp_path / "none.toml")
    with pytest.raises(TypeError, match="override"):
        ballbot.Controller(overrides={"control.rate_hz": object()})
