"""The controller in MuJoCo, a physics engine this project did not write (ballbot.mujoco): the
MJCF is the URDF's robot, the open-loop lean poles of both simulators agree within 1 %, and
ballbot.Controller keeps station for 30 s and recovers from a push there as it does in our
simulator. Needs the `mujoco` package (the `[mujoco]` extra; .ci/run installs it)."""

import os

import numpy as np
import pytest

import ballbot

if os.environ.get("CI"):
    import mujoco  # CI installs it: a missing package is a failure, not a skip
else:
    mujoco = pytest.importorskip("mujoco")

import ballbot.mujoco as bm


@pytest.mark.parametrize("variant", ["2dof", "7dof"])
def test_the_mjcf_is_the_urdfs_robot(variant):
    p = bm.MujocoPlant(variant, noise=False)
    m = ballbot.Model.cmu_ballbot(variant)
    # The URDF's massless links carry 1e-6 kg each in MuJoCo, which wants mass on moving bodies.
    assert sum(p.model.body_mass) == pytest.approx(m.total_mass, abs=1e-4)
    assert p.r == pytest.approx(ballbot.Sim(variant).ball_radius)
    assert len(p.arm_joints) == 2 * ballbot.Sim(variant).arm_dof
    lo, hi = p.model.actuator_ctrlrange[p.arm_act].T
    assert (hi > 0).all() and (lo == -hi).all()


def lean_poles_ours(variant):
    """The unstable poles of the planar x and y subsystems (ball and lean of each axis, the
    arms held) of our simulator at upright, largest first."""
    sim = ballbot.Sim(variant, seed=0, noise=False)
    n, h = sim.nq, 1e-6
    zero = np.zeros(n)
    poles = []
    for idx in ([0, 2], [1, 3]):
        def qdd(q, v):
            return sim.forward_dynamics(q, v, np.zeros(sim.nu))[idx]

        a = np.zeros((4, 4))
        a[0, 2] = a[1, 3] = 1.0
        for k, c in enumerate(idx):
            e = np.zeros(n)
            e[c] = h
            a[2:, k] = (qdd(e, zero) - qdd(-e, zero)) / (2 * h)
            a[2:, 2 + k] = (qdd(zero, e) - qdd(zero, -e)) / (2 * h)
        poles.append(max(np.linalg.eigvals(a).real))
    return sorted(poles, reverse=True)


def lean_poles_mujoco(variant):
    """The two unstable poles of MuJoCo's robot resting upright on its ball, legs up and the arm
    joints held: its discrete transition linearised by finite differences, contacts and all."""
    p = bm.MujocoPlant(variant, noise=False)
    m, d = p.model, p.data
    for _ in range(2000):
        mujoco.mj_step(m, d)  # settle into the contact on the legs
    p.retract_legs()
    p.hold_arms()
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    nx = 2 * m.nv + m.na
    a = np.zeros((nx, nx))
    mujoco.mjd_transitionFD(m, d, 1e-7, True, a, None, None, None)
    lam = np.log(np.linalg.eigvals(a).astype(complex)) / m.opt.timestep
    unstable = sorted((x for x in lam.real if x > 0.5), reverse=True)
    return unstable


@pytest.mark.parametrize("variant", ["2dof", "7dof"])
def test_the_open_loop_lean_poles_of_both_simulators_agree_within_1_percent(variant):
    ours, theirs = lean_poles_ours(variant), lean_poles_mujoco(variant)
    print(f"{variant}: lean poles ours {np.round(ours, 4)} 1/s, MuJoCo {np.round(theirs, 4)} 1/s")
    assert len(theirs) == 2, theirs
    for a, b in zip(ours, theirs):
        assert a > 1.0 and abs(b - a) <= 0.01 * a, (ours, theirs)


def closed_loop(ctrl, plant, ticks, on_tick=None):
    """Run the controller on `plant` (a MujocoPlant or, for comparison, our Sim) for `ticks`
    periods; the largest ball distance from the origin and lean (true state) after tick 1500."""
    worst = [0.0, 0.0]
    for k in range(ticks):
        if on_tick is not None:
            on_tick(k)
        cmd = ctrl.step(plant.sensors())
        plant.step(cmd)
        s = plant.state
        if k >= 1500:
            worst[0] = max(worst[0], float(np.linalg.norm(s["ball"])))
            worst[1] = max(worst[1], float(np.degrees(np.abs(s["lean"]).max())))
    return cmd, worst


class OurSim:
    """Our simulator behind the same plant interface, for the side-by-side runs."""

    def __init__(self, variant):
        self.sim = ballbot.Sim(variant, seed=0)
        self.sim.deploy_legs()
        self.steps = 2

    def sensors(self):
        s = self.sim.sensors
        names = ("t", "lean", "yaw", "rate", "ball_angle", "arm_position", "arm_position_incremental", "arm_torque")
        out = {n: getattr(s, n) for n in names}
        out["legs_deployed"] = self.sim.state.legs_deployed
        return out

    def step(self, cmd):
        if cmd.legs == "deploy" and not self.sim.state.legs_deployed:
            self.sim.deploy_legs()
        elif cmd.legs == "retract" and self.sim.state.legs_deployed:
            self.sim.retract_legs()
        for _ in range(self.steps):
            self.sim.step(cmd.u)

    def push(self, force, duration, height):
        self.sim.push("body", np.array([force[0], force[1], 0.0, 0.0, force[0] * height, 0.0]), duration)

    @property
    def state(self):
        q = self.sim.state.q
        return {"ball": q[:2].copy(), "lean": q[2:4].copy()}


def test_station_keeping_for_30_s_in_mujoco_meets_the_thesis_target():
    ctrl = ballbot.Controller(variant="7dof")
    plant = bm.MujocoPlant("7dof", seed=0)
    ctrl.send(request="balance")
    cmd, (ball, lean) = closed_loop(ctrl, plant, 15000)
    print(f"MuJoCo station keeping 30 s: ball within {ball:.4f} m, lean within {lean:.3f} deg")
    assert cmd.mode == "balancing"
    assert ball <= 0.02 and lean <= 1.0


def test_a_push_is_recovered_in_mujoco_as_in_our_simulator():
    # 50 N for 0.2 s, 1 m above the ball's centre (10 N s).
    results = {}
    for name, plant in (("mujoco", bm.MujocoPlant("2dof", seed=0)), ("ours", OurSim("2dof"))):
        ctrl = ballbot.Controller(variant="2dof")
        ctrl.send(request="balance")
        excursion = [0.0]

        def on_tick(k, plant=plant):
            if k == 2000:
                plant.push((50.0, 0.0), 0.2, 1.0)
            if k > 2000:
                excursion[0] = max(excursion[0], float(np.linalg.norm(plant.state["ball"])))

        cmd, _ = closed_loop(ctrl, plant, 6000, on_tick)
        final = float(np.linalg.norm(plant.state["ball"]))
        results[name] = (cmd.mode, excursion[0], final)
    print(f"push 10 N s at 1 m: {results}")
    for name, (mode, excursion, final) in results.items():
        assert mode == "balancing", name
        assert 0.02 < excursion < 1.0 and final < 0.05, (name, excursion, final)
    # The two engines agree on how far the push carries the robot, within a third.
    assert abs(results["mujoco"][1] - results["ours"][1]) <= 0.33 * results["ours"][1]
