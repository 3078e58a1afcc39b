"""Tests of `ballbot.Sim`, the Python binding of the simulator (crates/sim).

Shapes and names, determinism under a seed, typed errors that leave the state untouched,
payloads, pushes, legs, energy conservation of the exact configuration and fall detection.
The physics itself is validated in crates/sim/tests/physics.rs; these tests check that the
binding hands it over faithfully.

Run from the repository root: ``python3 -m pytest bindings/tests -q`` (scripts/test-python.sh
builds and installs the wheel first).
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

import ballbot

LEAN_X, LEAN_Y, YAW, ARM0 = 2, 3, 4, 5
NV = {"7dof": 19, "2dof": 9}
NU = {"7dof": 17, "2dof": 7}


@pytest.fixture(params=["7dof", "2dof"])
def variant(request):
    return request.param


def leaning(sim, lean=0.05):
    q = np.zeros(sim.nq)
    q[LEAN_X] = lean
    return q


def snapshot(sim):
    s = sim.state
    return (s.t, s.q.copy(), s.v.copy(), s.theta.copy(), s.fell, s.work_actuators)


def assert_same_snapshot(a, b):
    assert a[0] == b[0] and a[4] == b[4] and a[5] == b[5]
    for x, y in zip(a[1:4], b[1:4]):
        np.testing.assert_array_equal(x, y)


# ------------------------------------------------------------------------------------------
# Construction, names, shapes
# ------------------------------------------------------------------------------------------
def test_properties_and_names(variant):
    sim = ballbot.Sim(variant)
    model = ballbot.Model.cmu_ballbot(variant)
    arm = 7 if variant == "7dof" else 2
    assert sim.nq == sim.nv == NV[variant] == model.nv
    assert sim.nu == NU[variant] == 3 + 2 * arm
    assert sim.arm_dof == arm and sim.variant == variant
    assert sim.dt == 0.001 and sim.seed == 0 and sim.noise and sim.integrator == "rk4"
    assert sim.fall_angle == pytest.approx(math.radians(20))
    assert sim.joint_names == model.joint_names
    left = [f"left_j{i}" for i in range(1, arm + 1)]
    right = [f"right_j{i}" for i in range(1, arm + 1)]
    assert sim.joint_names == ["ball_x", "ball_y", "lean_x", "lean_y", "yaw"] + left + right
    assert sim.input_names == ["ball_x", "ball_y", "yaw"] + left + right
    assert 0.1 < sim.ball_radius < 0.2
    assert variant in repr(sim) and "nu=" in repr(sim)
    assert sim.t == 0.0 and sim.payload_mass == 0.0


def test_constructor_options():
    sim = ballbot.Sim("2dof", seed=7, dt=0.002, noise=False, integrator="semi_implicit_euler", fall_angle=0.5)
    assert (sim.seed, sim.dt, sim.noise, sim.integrator, sim.fall_angle) == (7, 0.002, False, "semi_implicit_euler", 0.5)
    assert ballbot.Sim(noise=False).fall_angle == pytest.approx(math.pi)
    sim.step()
    assert sim.t == pytest.approx(0.002)
    for kwargs, word in (
        ({"variant": "3dof"}, "3dof"),
        ({"dt": 0.0}, "dt"),
        ({"dt": 0.5}, "dt"),
        ({"dt": float("nan")}, "dt"),
        ({"integrator": "rk45"}, "integrator"),
        ({"fall_angle": -1.0}, "fall_angle"),
    ):
        with pytest.raises(ballbot.SimError, match=word):
            ballbot.Sim(**kwargs)
    with pytest.raises(ValueError):
        ballbot.Sim("3dof")
    with pytest.raises(TypeError):
        ballbot.Sim("7dof", seed="zero")


def test_state_and_sensor_shapes(variant):
    sim = ballbot.Sim(variant)
    s = sim.step()
    assert isinstance(s, ballbot.SimState)
    assert s.t == pytest.approx(sim.dt)
    for x, n in ((s.q, sim.nv), (s.v, sim.nv), (s.theta, 2)):
        assert x.shape == (n,) and x.dtype == np.float64
    assert s.fell is False and s.fall_time is None and s.legs_deployed is False
    assert isinstance(s.work_actuators, float) and isinstance(s.work_external, float) and isinstance(s.dissipated, float)
    z = sim.sensors
    assert isinstance(z, ballbot.Sensors)
    assert isinstance(z.t, float) and isinstance(z.yaw, float)
    assert z.lean.shape == (2,) and z.rate.shape == (3,) and z.ball_angle.shape == (2,)
    for x in (z.arm_position, z.arm_position_incremental, z.arm_torque):
        assert x.shape == (2 * sim.arm_dof,) and x.dtype == np.float64
    assert z.t < sim.state.t  # one tick of latency
    assert sim.applied_torques.shape == (sim.nu,)
    assert "SimState" in repr(s) and "Sensors" in repr(z)


def test_state_is_a_snapshot():
    sim = ballbot.Sim(noise=False)
    sim.reset(leaning(sim))
    before = sim.state
    q0 = before.q.copy()
    assert before.q is before.q  # the same array on every access
    for _ in range(50):
        sim.step()
    np.testing.assert_array_equal(before.q, q0)
    assert sim.state.t > before.t
    # mutating a snapshot does not reach the simulator
    s = sim.state
    s.q[:] = 1.0
    assert sim.state.q[0] != 1.0


def test_step_without_u_is_zero_torque_and_reset_defaults_to_zeros(variant):
    a, b = ballbot.Sim(variant), ballbot.Sim(variant)
    for sim in (a, b):
        sim.reset(leaning(sim, 0.02))
    for _ in range(100):
        a.step()
        b.step(np.zeros(b.nu))
    assert_same_snapshot(snapshot(a), snapshot(b))
    s = a.reset()
    assert s.t == 0.0
    np.testing.assert_array_equal(s.q, np.zeros(a.nv))
    np.testing.assert_array_equal(s.v, np.zeros(a.nv))
    q = np.linspace(-0.1, 0.1, a.nv)
    v = np.linspace(0.2, -0.2, a.nv)
    s = a.reset(q, v=v)
    np.testing.assert_array_equal(s.q, q)
    np.testing.assert_array_equal(s.v, v)
    # strided views are accepted, like the model's inputs
    s = a.reset(np.repeat(q, 2)[::2])
    np.testing.assert_array_equal(s.q, q)


# ------------------------------------------------------------------------------------------
# Determinism
# ------------------------------------------------------------------------------------------
def pd_on_legs(seed, seconds=2.0):
    """Legs down, a joint PD on the noisy arm encoders: the noise reaches the state."""
    sim = ballbot.Sim("7dof", seed=seed)
    sim.deploy_legs()
    u = np.zeros(sim.nu)
    for _ in range(round(seconds / sim.dt)):
        z = sim.sensors
        v = sim.state.v
        u[3:] = -40.0 * (z.arm_position - 0.2) - 2.0 * v[ARM0:]
        s = sim.step(u)
    assert s.legs_deployed and not s.fell
    z = sim.sensors
    return s, z


def test_same_seed_is_identical_and_seeds_differ():
    a, za = pd_on_legs(1)
    b, zb = pd_on_legs(1)
    c, zc = pd_on_legs(2)
    assert a.t == b.t == pytest.approx(2.0)
    for name in ("q", "v", "theta"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    for name in ("lean", "rate", "ball_angle", "arm_position", "arm_position_incremental", "arm_torque"):
        np.testing.assert_array_equal(getattr(za, name), getattr(zb, name))
    assert a.work_actuators == b.work_actuators
    assert not np.array_equal(a.q, c.q)
    assert not np.array_equal(za.arm_position, zc.arm_position)
    # the arms went towards the PD's target (0.2 rad), through the noise and the gravity sag
    np.testing.assert_allclose(a.q[ARM0:], 0.2, atol=0.15)


def test_noise_off_reads_the_truth():
    sim = ballbot.Sim(noise=False)
    q = leaning(sim, 0.03)
    q[ARM0 + 3] = 0.4
    sim.reset(q)
    sim.step()
    sim.step()  # the IMU samples every 2 ms, the encoders every 1 ms
    z, s = sim.sensors, sim.state
    assert z.t == s.t  # no latency
    np.testing.assert_array_equal(z.lean, s.q[LEAN_X:YAW])
    np.testing.assert_array_equal(z.arm_position, s.q[ARM0:])


def test_copy_runs_identically():
    sim = ballbot.Sim(seed=3)
    sim.reset(leaning(sim, 0.01))
    for _ in range(20):
        sim.step()
    twin = copy.deepcopy(sim)
    u = np.full(sim.nu, 0.5)
    for _ in range(100):
        sim.step(u)
        twin.step(u)
    assert_same_snapshot(snapshot(sim), snapshot(twin))
    np.testing.assert_array_equal(sim.sensors.lean, twin.sensors.lean)


# ------------------------------------------------------------------------------------------
# Errors
# ------------------------------------------------------------------------------------------
def test_exception_hierarchy():
    assert issubclass(ballbot.SimError, ValueError)
    assert issubclass(ballbot.FallenError, ballbot.SimError)
    assert issubclass(ballbot.SimUnknownFrameError, ballbot.SimError)
    assert issubclass(ballbot.SimUnknownFrameError, ballbot.UnknownFrameError)
    assert issubclass(ballbot.SimUnknownFrameError, KeyError)
    assert not issubclass(ballbot.SimError, ballbot.ModelError)


def test_bad_inputs_raise_sim_error_and_leave_the_state_untouched(variant):
    sim = ballbot.Sim(variant)
    sim.reset(leaning(sim, 0.01))
    for _ in range(10):
        sim.step()
    before = snapshot(sim)
    u = np.zeros(sim.nu)
    u[4] = np.nan
    with pytest.raises(ballbot.SimError, match=r"`u`\[4\] is not finite"):
        sim.step(u)
    u[4] = np.inf
    with pytest.raises(ballbot.SimError, match="not finite"):
        sim.step(u)
    with pytest.raises(ballbot.SimError) as e:
        sim.step(np.zeros(3))
    assert f"`u` has length 3, expected {sim.nu}" in str(e.value)
    with pytest.raises(ballbot.SimError, match="`q` has length 2"):
        sim.reset(np.zeros(2))
    with pytest.raises(ballbot.SimError, match="`v`"):
        sim.reset(None, np.full(sim.nv, np.nan))
    for bad in (np.zeros((1, sim.nu)), 0.0, "u"):
        with pytest.raises(TypeError, match="`u`.*float64"):
            sim.step(bad)
    with pytest.raises(ballbot.SimError, match="`tau`"):
        sim.forward_dynamics(np.zeros(sim.nv), np.zeros(sim.nv), np.zeros(sim.nv))
    assert_same_snapshot(before, snapshot(sim))
    # the rejected calls did not advance time: the next step is the 11th
    assert sim.step().t == pytest.approx(11 * sim.dt)


def test_push_errors():
    sim = ballbot.Sim()
    before = snapshot(sim)
    wrench = np.array([10.0, 0, 0, 0, 0, 0])
    with pytest.raises(KeyError) as e:
        sim.push("no_such_frame", wrench, 0.1)
    assert isinstance(e.value, ballbot.SimUnknownFrameError)
    assert isinstance(e.value, ballbot.SimError)
    assert isinstance(e.value, ballbot.UnknownFrameError)
    assert str(e.value) == "no frame named `no_such_frame`"
    with pytest.raises(ballbot.SimError, match="`wrench` has length 3, expected 6"):
        sim.push("body", np.zeros(3), 0.1)
    with pytest.raises(ballbot.SimError, match="`wrench`"):
        sim.push("body", np.full(6, np.nan), 0.1)
    with pytest.raises(ballbot.SimError, match="duration"):
        sim.push("body", wrench, -1.0)
    with pytest.raises(TypeError, match="`wrench`"):
        sim.push("body", [[10.0, 0, 0, 0, 0, 0]], 0.1)
    with pytest.raises(KeyError):
        sim.schedule_push(1.0, "nowhere", wrench, 0.1)
    sim.step()
    sim.reset()
    assert_same_snapshot(before, snapshot(sim))


def test_payload_errors():
    sim = ballbot.Sim()
    for mass in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ballbot.SimError, match="mass"):
            sim.add_payload("left_hand", mass)
    with pytest.raises(ballbot.SimError, match="attachment"):
        sim.add_payload("left_foot", 1.0)
    with pytest.raises(ballbot.SimError, match="inertia"):
        # principal moments against the triangle inequality
        sim.add_payload("left_hand", 2.0, inertia=np.diag([1.0, 0.1, 0.1]))
    with pytest.raises(ballbot.SimError, match="inertia"):
        sim.add_payload("left_hand", 2.0, inertia=np.array([[1.0, 0.5, 0], [0, 1.0, 0], [0, 0, 1.0]]))
    with pytest.raises(ballbot.SimError, match=r"\(3, 3\)"):
        sim.add_payload("left_hand", 2.0, inertia=np.eye(2))
    with pytest.raises(ballbot.SimError, match="`com` has length 2"):
        sim.add_payload("left_hand", 2.0, com=np.zeros(2))
    with pytest.raises(TypeError, match="`inertia`"):
        sim.add_payload("left_hand", 2.0, inertia="eye")
    with pytest.raises(ballbot.SimError, match="no payload"):
        sim.set_payload_mass("right_hand", 1.0)
    assert sim.payload_mass == 0.0 and sim.payload("left_hand") is None
    sim.add_payload("left_hand", 2.0)
    with pytest.raises(ballbot.SimError, match="mass"):
        sim.set_payload_mass("left_hand", -3.0)
    assert sim.payload("left_hand") == 2.0


def test_fall_detection_and_fallen_error():
    sim = ballbot.Sim()
    sim.reset(leaning(sim, 0.1))
    s = sim.state
    while not s.fell:
        assert s.t < 5.0, "the open-loop robot did not fall"
        s = sim.step()
    assert s.fall_time == s.t and 0.1 < s.fall_time < 3.0
    tilt = math.acos(math.cos(s.q[LEAN_X]) * math.cos(s.q[LEAN_Y]))
    assert tilt > sim.fall_angle
    before = snapshot(sim)
    with pytest.raises(ballbot.FallenError, match="fell at t = ") as e:
        sim.step()
    assert isinstance(e.value, ballbot.SimError) and isinstance(e.value, ValueError)
    with pytest.raises(ballbot.FallenError):
        sim.step(np.zeros(sim.nu))
    assert_same_snapshot(before, snapshot(sim))
    assert "fallen" in repr(sim)
    s = sim.reset()
    assert not s.fell and s.fall_time is None and s.t == 0.0
    sim.step()


# ------------------------------------------------------------------------------------------
# Physics through the binding
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("variant", ["7dof", "2dof"])
def test_energy_is_conserved_without_noise_and_input(variant):
    sim = ballbot.Sim(variant, noise=False)
    q = leaning(sim, 0.05)
    q[LEAN_Y] = -0.02
    v = np.zeros(sim.nv)
    v[LEAN_X] = 0.2
    k = np.arange(ARM0, sim.nv)
    q[ARM0:] = 0.3 * np.sin(0.7 * k)
    v[ARM0:] = np.cos(1.3 * k)
    sim.reset(q, v)
    e0 = sim.energy()
    worst = 0.0
    for i in range(1000):
        sim.step()
        if i % 100 == 99:
            worst = max(worst, abs(sim.energy() - e0))
    assert sim.state.t == pytest.approx(1.0)
    assert abs(sim.state.q[LEAN_X] - q[LEAN_X]) > 0.01, "it moved"
    assert worst / abs(e0) < 1e-6, f"relative energy drift {worst / abs(e0):.2e}"
    assert sim.state.work_actuators == 0.0 and sim.state.dissipated == 0.0


def time_to_lean(payload_kg, where="both_hands", deg=20.0):
    """Open-loop fall of the rigid robot, arms raised forward, from 0.01 rad."""
    sim = ballbot.Sim(noise=False)
    for name in sim.joint_names[ARM0:]:
        sim.set_locked(name)
    q = leaning(sim, 0.01)
    q[sim.joint_names.index("left_j1")] = math.pi / 2
    q[sim.joint_names.index("right_j1")] = math.pi / 2
    sim.reset(q)
    if payload_kg:
        sim.add_payload(where, payload_kg)
    while sim.t < 5.0:
        s = sim.step()
        if s.q[LEAN_X] > math.radians(deg):
            return s.t
    return math.inf


def test_payload_changes_the_dynamics():
    t0 = time_to_lean(0.0)
    t10 = time_to_lean(10.0)
    assert math.isfinite(t0) and t10 < t0 - 0.02, (t0, t10)


def test_payload_add_change_remove():
    sim = ballbot.Sim(noise=False)
    sim.deploy_legs()
    e0 = sim.energy()
    sim.add_payload("both_hands", 4.0, com=np.array([0.0, 0.0, 0.05]), inertia=np.diag([0.01, 0.01, 0.01]))
    assert sim.payload_mass == 4.0 and sim.payload("both") == 4.0
    assert sim.energy() != e0  # the payload's weight counts
    sim.set_payload_mass("both_hands", 6.0)
    assert sim.payload_mass == 6.0
    sim.add_payload("forearms", 1.0)
    assert sim.payload_mass == 7.0
    assert sim.remove_payload("both_hands") is True
    assert sim.remove_payload("both_hands") is False
    assert sim.remove_payload("forearms") is True
    assert sim.energy() == pytest.approx(e0, abs=1e-9)
    # arms hanging free under gravity: a hand payload makes them swing differently
    plain, loaded = ballbot.Sim(noise=False), ballbot.Sim(noise=False)
    for s in (plain, loaded):
        s.deploy_legs()
    loaded.add_payload("left_hand", 3.0)
    for _ in range(200):
        plain.step()
        loaded.step()
    left = slice(ARM0, ARM0 + plain.arm_dof)
    right = slice(ARM0 + plain.arm_dof, plain.nv)
    assert np.max(np.abs(plain.state.q[left] - loaded.state.q[left])) > 1e-3
    np.testing.assert_allclose(plain.state.q[right], loaded.state.q[right], atol=1e-12)
    # reset removes payloads
    loaded.reset()
    assert loaded.payload_mass == 0.0


def test_push_moves_the_robot():
    still, pushed = ballbot.Sim(noise=False), ballbot.Sim(noise=False)
    wrench = np.array([80.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    pushed.push("body", wrench, 0.1)
    for _ in range(300):
        still.step()
        pushed.step()
    dq = pushed.state.q - still.state.q
    assert abs(dq[LEAN_X]) > 0.01 and abs(dq[0]) > 1e-3, dq[:5]
    assert abs(dq[1]) < 1e-3 * abs(dq[0])  # a push along x moves the robot along x
    assert pushed.state.work_external > 0.1 and still.state.work_external == 0.0
    # with the legs down the base stays where it is
    legs = ballbot.Sim(noise=False)
    legs.deploy_legs()
    legs.push("body", wrench, 0.1)
    for _ in range(300):
        s = legs.step()
    np.testing.assert_array_equal(s.q[:YAW], np.zeros(4))


def test_legs_hold_the_base_and_stop_fall_detection():
    sim = ballbot.Sim()
    sim.reset(leaning(sim, 0.4))  # beyond the fall angle (20 deg)
    sim.deploy_legs()
    assert sim.state.legs_deployed and "legs deployed" in repr(sim)
    for _ in range(100):
        s = sim.step()
    assert not s.fell and s.q[LEAN_X] == 0.4 and s.v[LEAN_X] == 0.0
    sim.retract_legs()
    s = sim.step()
    assert s.fell and not s.legs_deployed
    assert not sim.reset().legs_deployed


def test_set_locked_holds_a_joint():
    sim = ballbot.Sim(noise=False)
    sim.deploy_legs()
    sim.set_locked("left_j2")
    sim.set_locked(ARM0 + sim.arm_dof + 1)  # right_j2
    assert sim.is_locked("left_j2") and sim.is_locked("right_j2") and not sim.is_locked("left_j1")
    for _ in range(100):
        s = sim.step()
    assert s.q[ARM0 + 1] == 0.0 and s.q[ARM0 + sim.arm_dof + 1] == 0.0
    sim.set_locked("left_j2", False)
    assert not sim.is_locked("left_j2")
    with pytest.raises(KeyError):
        sim.set_locked("no_such_joint")
    with pytest.raises(ballbot.SimError, match="out of range"):
        sim.set_locked(sim.nv)
    with pytest.raises(TypeError):
        sim.set_locked(1.5)


def test_scheduled_events_are_rewound_by_reset():
    sim = ballbot.Sim(noise=False)
    sim.schedule_deploy_legs(0.0)
    sim.schedule_payload(0.05, "right_hand", 2.0)
    sim.schedule_set_payload_mass(0.1, "right_hand", 3.0)
    sim.schedule_push(0.1, "ee_left", np.array([0.0, 20.0, 0.0, 0.0, 0.0, 0.0]), 0.05)
    sim.schedule_remove_payload(0.2, "right_hand")
    sim.schedule_retract_legs(0.3)
    sim.reset()
    masses = []
    for _ in range(350):
        s = sim.step()
        masses.append((round(s.t, 6), sim.payload_mass, s.legs_deployed))
    seen = {m for _, m, _ in masses}
    assert seen == {0.0, 2.0, 3.0}
    assert masses[99][2] and not masses[-1][2]
    assert sim.state.work_external != 0.0
    with pytest.raises(ballbot.SimError, match="past"):
        sim.schedule_deploy_legs(0.1)
    with pytest.raises(ballbot.SimError):
        sim.schedule_deploy_legs(float("nan"))
    sim.reset()
    assert sim.payload_mass == 0.0 and sim.state.legs_deployed


def test_forward_dynamics_matches_a_step(variant):
    sim = ballbot.Sim(variant, noise=False)
    q = leaning(sim, 0.05)
    a = sim.forward_dynamics(q, np.zeros(sim.nv), np.zeros(sim.nu))
    assert a.shape == (sim.nv,) and a[LEAN_X] > 0  # it falls forward
    sim.reset(q)
    s = sim.step()
    np.testing.assert_allclose(s.v / sim.dt, a, rtol=1e-2, atol=1e-3 * np.max(np.abs(a)))


def test_example_script_runs():
    """examples/sim_open_loop.py, the README-sized example, keeps working."""
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "examples" / "sim_open_loop.py"
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.startswith("fell at t = "), out.stdout + out.stderr
