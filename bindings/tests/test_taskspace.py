"""ballbot.ResidualObserver and ballbot.TaskSpaceImpedance against ballbot.Sim."""

import numpy as np
import pytest

import ballbot


def bent_arms():
    q = np.zeros(19)
    for a, sign in ((5, 1.0), (12, -1.0)):
        q[a] = 0.4
        q[a + 1] = 0.25 * sign
        q[a + 3] = 1.4
    return q


def exact_sim(q):
    sim = ballbot.Sim("7dof", seed=0, noise=False)
    sim.reset(q)
    sim.deploy_legs()
    return sim


def hold_torques(sim, q_hold, model):
    """A joint PD plus the model gravity on both arms (inputs after drive x, y and yaw)."""
    s = sim.state
    g = model.gravity(s.q)
    u = np.zeros(sim.nu)
    u[3:] = g[5:] + 60.0 * (q_hold[5:] - s.q[5:]) - 3.0 * s.v[5:]
    return u


def test_observer_reads_a_push_on_the_hand_as_its_wrench():
    q = bent_arms()
    sim = exact_sim(q)
    model = ballbot.Model.cmu_ballbot("7dof")
    obs = ballbot.ResidualObserver(gain=100.0, dt=0.002)
    force = np.array([10.0, -5.0, 15.0, 0.0, 0.0, 0.0])
    for k in range(1000):
        if k == 250:
            sim.push("ee_right", force, 10.0)
        u = hold_torques(sim, q, model)
        tau = np.zeros(19)
        tau[5:] = sim.sensors.arm_torque
        r = obs.step(sim.state.q, sim.state.v, tau)
        if k == 200:
            obs.tare()
        for _ in range(2):
            sim.step(u)
    j = model.frame_jacobian(sim.state.q, "ee_right")
    expected = j.T @ force
    assert np.allclose(r[5:], expected[5:], atol=1e-3 * np.linalg.norm(expected))
    assert np.allclose(obs.wrench("right"), force, atol=0.05)
    # A 15 N upward push reads as a negative payload of 15 / 9.81 kg.
    assert obs.payload_mass("right") == pytest.approx(-15.0 / 9.81, abs=0.01)
    assert np.allclose(obs.wrench("left"), 0.0, atol=0.05)


def test_observer_rejects_bad_arguments():
    with pytest.raises(ValueError, match="gain"):
        ballbot.ResidualObserver(gain=600.0, dt=0.002)
    obs = ballbot.ResidualObserver()
    with pytest.raises(ValueError, match="length"):
        obs.step(np.zeros(18), np.zeros(19), np.zeros(19))
    with pytest.raises(ValueError, match="arm"):
        obs.wrench("middle")


def test_task_space_impedance_moves_the_hand_to_a_target():
    q = bent_arms()
    sim = exact_sim(q)
    ctrl = ballbot.TaskSpaceImpedance("right", gains="table_5_1")
    left = ballbot.TaskSpaceImpedance("left", gains="table_5_1")
    ctrl.start(0.0, q)
    left.start(0.0, q)
    p0, quat0 = ctrl.hand_pose(q)
    goal = p0 + np.array([-0.1, -0.05, 0.08])
    ctrl.set_target(0.1, goal, quat0, q, duration=2.0)
    idx = [i - 2 for i in ctrl.joint_indices]
    idx_left = [i - 2 for i in left.joint_indices]
    t = 0.0
    while t < 4.0:
        s = sim.state
        u = np.zeros(sim.nu)
        u[idx] = ctrl.step(t, s.q, s.v)
        u[idx_left] = left.step(t, s.q, s.v)
        for _ in range(4):
            sim.step(u)
        t += 0.004
    p, _ = ctrl.hand_pose(sim.state.q)
    assert np.linalg.norm(p - goal) < 2e-3
    assert ctrl.status == "ok"


def test_task_space_impedance_refuses_bad_targets_and_holds_on_nan():
    q = bent_arms()
    ctrl = ballbot.TaskSpaceImpedance("right")
    ctrl.start(0.0, q)
    p0, quat0 = ctrl.hand_pose(q)
    with pytest.raises(ValueError, match="quaternion"):
        ctrl.set_target(0.0, p0, np.array([0.0, 0.0, 0.0, 2.0]), q)
    with pytest.raises(ValueError, match="reach"):
        ctrl.set_target(0.0, p0 + np.array([2.0, 0.0, 0.0]), quat0, q)
    with pytest.raises(ValueError, match="motion law"):
        ctrl.set_force_target(np.zeros(6))
    good = ctrl.step(0.0, q, np.zeros(19))
    bad_q = q.copy()
    bad_q[7] = np.nan
    held = ctrl.step(0.004, bad_q, np.zeros(19))
    assert ctrl.status == "held"
    assert np.array_equal(held, good)
    with pytest.raises(ValueError, match="law"):
        ballbot.TaskSpaceImpedance("right", law="telepathy")
