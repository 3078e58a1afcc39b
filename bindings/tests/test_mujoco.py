"""The controller in MuJoCo, a physics engine this project did not write (ballbot.mujoco): the
MJCF is the URDF's robot, the open-loop lean poles of both simulators agree within 1 %, and
ballbot.Controller keeps station for 30 s, recovers from a push and lifts an unknown 10 kg
payload with the 2-DOF arms, moves the 7-DOF arms, follows an end-effector move and rolls to a
whole-body plan's target with the MPC there as it does in our simulator (the figures, ours |
MuJoCo | thesis, are in docs/MUJOCO.md; run with -s to print them). Needs the `mujoco` package
(the `[mujoco]` extra; .ci/run installs it)."""

import os
from typing import Callable, Optional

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
    # A payload in both hands is two halves at the (massless) end-effector bodies.
    assert p.payload("both_hands") == 0.0
    p.add_payload(10.0, "both_hands")
    assert p.payload("left_hand") == pytest.approx(5.0) and p.payload("right_hand") == pytest.approx(5.0)
    assert sum(p.model.body_mass) == pytest.approx(m.total_mass + 10.0, abs=1e-4)
    assert p.model.body_subtreemass[0] == pytest.approx(m.total_mass + 10.0, abs=1e-4)
    p.remove_payload("both_hands")
    assert sum(p.model.body_mass) == pytest.approx(m.total_mass, abs=1e-4)
    with pytest.raises(ValueError):
        p.add_payload(-1.0)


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

    def add_payload(self, mass: float, where: str = "both_hands") -> None:
        self.sim.add_payload(where, mass)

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


def test_the_controllers_arm_moves_and_payload_sensing_are_validated():
    with pytest.raises(ValueError, match="payload_sensing"):
        ballbot.Controller(variant="2dof", overrides={"control.payload_sensing": "scales"})
    ctrl = ballbot.Controller(variant="2dof")
    with pytest.raises(ValueError, match="3 joint angles for 4 arm joints"):
        ctrl.move_arms(np.zeros(3), 1.0)
    with pytest.raises(ValueError):  # beyond the joints' velocity or the plan's acceleration limit
        ctrl.move_arms(np.array([3.0, 0.0, 3.0, 0.0]), 0.2)
    ctrl.move_arms(np.array([0.5, 0.0, 0.5, 0.0]), 1.0, at=1.0)
    with pytest.raises(ValueError, match="overlaps"):
        ctrl.move_arms(np.zeros(4), 1.0, at=1.5)
    ctrl.move_arms(np.zeros(4), 1.0, at=2.0)
    with pytest.raises(ValueError, match="whole-body"):
        ballbot.Controller(variant="7dof", overrides=WB_OVERRIDES).move_arms(np.zeros(14), 1.0)


def scripted_run(ctrl: ballbot.Controller, plant, duration: float, script: Optional[Callable[[float], None]] = None) -> dict:
    """Run `ctrl` on `plant` for `duration` s of plant time, calling `script(t)` before each
    step: the true ball position and lean, the measured arm joints, the commands' modes and
    payload estimates per tick."""
    n = round(duration / ctrl.period)
    t = np.arange(n) * ctrl.period
    ball, lean, mass = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros(n)
    arm = np.zeros((n, ctrl.n_arm))
    modes = []
    for k in range(n):
        if script is not None:
            script(t[k])
        sensors = plant.sensors()
        cmd = ctrl.step(sensors)
        plant.step(cmd)
        s = plant.state
        ball[k], lean[k], mass[k], arm[k] = s["ball"], s["lean"], cmd.payload_kg, sensors["arm_position"]
        modes.append(cmd.mode)
    return {"t": t, "ball": ball, "lean": lean, "payload_kg": mass, "arm": arm, "modes": modes}


# lift-10kg-2dof (3.3.1, Fig. 3.7) as our scenario runs it (src/scenario/experiments/payload_2dof.rs):
# a 10 kg point payload grasped, half in each hand, as both arms' shoulder flexion (alpha, joint
# 1) starts a minimum-jerk lift 0 -> 80 deg of 2.5 s, 2 s after balancing starts (our scenario
# balances from t = 0, the Controller from 1 s after the balance request, when its legs are
# up), run to 8 s after the grasp, the error steady from 3 s after the lift.
LIFT_GRASP_S, LIFT_S, LIFT_DEG, LIFT_END_S, SETTLE_S = 3.0, 2.5, 80.0, 11.0, 3.0


def lift_10kg_2dof(plant) -> dict:
    """lift-10kg-2dof on `plant` through ballbot.Controller weighing the payload from the joint
    torques (control.payload_sensing): the largest ball error after the grasp, the largest one
    from SETTLE_S after the lift, the mass estimate and the lean over the last second (deg)."""
    ctrl = ballbot.Controller(variant="2dof", overrides={"control.payload_sensing": "two-dof-torque"})
    ctrl.send(request="balance")
    alpha = np.radians(LIFT_DEG)
    ctrl.move_arms(np.array([alpha, 0.0, alpha, 0.0]), LIFT_S, at=LIFT_GRASP_S)
    grasped = [False]

    def grasp(t: float) -> None:
        if not grasped[0] and t >= LIFT_GRASP_S - 1e-9:
            plant.add_payload(10.0, "both_hands")
            grasped[0] = True

    r = scripted_run(ctrl, plant, LIFT_END_S, grasp)
    err = np.linalg.norm(r["ball"], axis=1)  # the station target is the origin
    t = r["t"]
    last = t >= LIFT_END_S - 1.0
    return {
        "mode": r["modes"][-1],
        "ball_error_max_m": float(err[t >= LIFT_GRASP_S].max()),
        "ball_error_steady_m": float(err[t >= LIFT_GRASP_S + LIFT_S + SETTLE_S].max()),
        "mass_estimate_kg": float(r["payload_kg"][last].mean()),
        "lean_steady_deg": float(np.degrees(r["lean"][last, 0].mean())),
    }


def test_lift_10kg_2dof_in_mujoco_meets_the_thesis_target_as_in_our_simulator():
    results = {name: lift_10kg_2dof(plant) for name, plant in (("mujoco", bm.MujocoPlant("2dof", seed=0)), ("ours", OurSim("2dof")))}
    print(f"lift-10kg-2dof: {results}")
    for name, r in results.items():
        assert r["mode"] == "balancing", name
        # Thesis 3.3.1: ball error <= 0.045 m transient, <= 0.02 m steady.
        assert r["ball_error_max_m"] <= 0.045 and r["ball_error_steady_m"] <= 0.02, (name, r)
        # The unknown payload is weighed from the joint torques.
        assert abs(r["mass_estimate_kg"] - 10.0) <= 1.0, (name, r)
    # The lean that balances 10 kg at 80 deg is physics: the two engines agree on it.
    m, o = results["mujoco"]["lean_steady_deg"], results["ours"]["lean_steady_deg"]
    assert abs(m) > 2.0 and abs(m - o) <= 0.05 * abs(o), (m, o)


# single-arm-extension (4.6.2.1, Fig. 4.25) and double-arm-flexion (4.6.2.2, Fig. 4.26) as our
# scenarios run them (src/scenario/experiments/arms_7dof.rs): a minimum-jerk joint move of 3 s,
# 2 s after balancing starts, run to 12 s after the move starts, the error steady from 3 s after it.
ARMS_START_S, ARMS_MOVE_S, ARMS_END_S = 3.0, 3.0, 15.0
SHOULDER_FLEXION, ELBOW = 0, 3


def arm_motion_7dof(plant, target: np.ndarray) -> dict:
    """A 7-DOF arm motion to the joint angles `target` (14,) on `plant` through
    ballbot.Controller: the largest ball error over the run after balancing starts, and from
    3 s after the move per axis (motion axis x, other axis y), the lean over the last second."""
    ctrl = ballbot.Controller(variant="7dof")
    ctrl.send(request="balance")
    ctrl.move_arms(target, ARMS_MOVE_S, at=ARMS_START_S)
    r = scripted_run(ctrl, plant, ARMS_END_S)
    t, ball = r["t"], r["ball"]
    steady = t >= ARMS_START_S + ARMS_MOVE_S + 3.0
    return {
        "mode": r["modes"][-1],
        "ball_error_max_m": float(np.linalg.norm(ball[t >= 2.0], axis=1).max()),
        "ball_error_steady_x_m": float(np.abs(ball[steady, 0]).max()),
        "ball_error_steady_y_m": float(np.abs(ball[steady, 1]).max()),
        "lean_steady_deg": float(np.degrees(r["lean"][t >= ARMS_END_S - 1.0, 0].mean())),
    }


def single_arm_extension() -> np.ndarray:
    q = np.zeros(14)
    q[7 + SHOULDER_FLEXION] = np.radians(90.0)  # the right arm straight forward
    return q


def double_arm_flexion() -> np.ndarray:
    q = np.zeros(14)
    q[ELBOW] = q[7 + ELBOW] = np.radians(90.0)
    return q


@pytest.mark.parametrize("name,target", [("single-arm-extension", single_arm_extension()), ("double-arm-flexion", double_arm_flexion())])
def test_7dof_arm_motions_in_mujoco_meet_the_thesis_targets_as_in_our_simulator(name: str, target: np.ndarray):
    results = {p: arm_motion_7dof(plant, target) for p, plant in (("mujoco", bm.MujocoPlant("7dof", seed=0)), ("ours", OurSim("7dof")))}
    print(f"{name}: {results}")
    for p, r in results.items():
        assert r["mode"] == "balancing", (p, r)
        # Thesis 4.6.2: steady ball error <= 0.15 m along the motion, <= 0.05 m across it.
        assert r["ball_error_steady_x_m"] <= 0.15 and r["ball_error_steady_y_m"] <= 0.05, (p, r)
    m, o = results["mujoco"]["lean_steady_deg"], results["ours"]["lean_steady_deg"]
    assert abs(m) > 1.0 and abs(m - o) <= 0.05 * abs(o), (m, o)


def min_jerk(tau: float) -> float:
    """The minimum-jerk profile s(tau), 0 -> 1 over tau in [0, 1]."""
    tau = min(max(tau, 0.0), 1.0)
    return tau**3 * (10.0 - 15.0 * tau + 6.0 * tau * tau)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The product of quaternions (w, x, y, z)."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    ])


def quat_mat(q: np.ndarray) -> np.ndarray:
    """The rotation matrix of the quaternion (w, x, y, z)."""
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(q, dtype=float))
    return out.reshape(3, 3)


def slerp(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    """The quaternion s of the way from a to b on the shorter arc."""
    d = float(a @ b)
    if d < 0.0:
        b, d = -b, -d
    theta = np.arccos(min(d, 1.0))
    if theta < 1e-9:
        return a
    return (np.sin((1 - s) * theta) * a + np.sin(s * theta) * b) / np.sin(theta)


def rotation_error(r: np.ndarray, r_ref: np.ndarray) -> float:
    """The angle (rad) of the rotation between two rotation matrices."""
    return float(np.arccos(np.clip((np.trace(r_ref.T @ r) - 1.0) / 2.0, -1.0, 1.0)))


class MujocoHand:
    """The right hand's true pose in MuJoCo (position, rotation matrix)."""

    def __init__(self, plant: bm.MujocoPlant):
        self.plant = plant
        self.body = mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_BODY, "ee_right")

    def __call__(self) -> tuple:
        d = self.plant.data
        return d.xpos[self.body].copy(), d.xmat[self.body].reshape(3, 3).copy()


class OurHand:
    """The right hand's true pose in our simulator (position, rotation matrix)."""

    def __init__(self, plant: "OurSim"):
        self.plant = plant
        self.model = ballbot.Model.cmu_ballbot("7dof")

    def __call__(self) -> tuple:
        pose = self.model.frame_pose(self.plant.sim.state.q, "ee_right")
        return pose[:3, 3].copy(), pose[:3, :3].copy()


# ee-min-jerk (5.4.2.1, Figs. 5.5-5.6, Table 5.1) as our scenario runs it
# (src/scenario/experiments/ee_min_jerk.rs): the arms first to the scenario's start pose (shoulder
# flexion 0.2, abduction 0.15, elbow 1.4 rad; a joint move here, where the scenario starts in
# it), then the right hand's end-effector target through Controller.send_ee, the daemon's: 0.27 m
# up and in toward (-0.3, 0.2, 0.9) and turned -90 deg about the world y axis, in 5.5 s.
EE_POSE_START_S, EE_POSE_S, EE_START_S, EE_MOVE_S, EE_END_S = 2.0, 3.0, 8.0, 5.5, 18.0


def ee_min_jerk(plant, hand: Callable[[], tuple]) -> dict:
    """ee-min-jerk on `plant` through ballbot.Controller: the true hand's largest position and
    rotation errors from the minimum-jerk reference over the move and after it, its final errors
    from the goal, and the largest ball error."""
    ctrl = ballbot.Controller(variant="7dof")
    ctrl.send(request="balance")
    q = np.zeros(14)
    for a in (0, 7):
        q[a + 0], q[a + 1], q[a + 3] = 0.2, 0.15, 1.4
    ctrl.move_arms(q, EE_POSE_S, at=EE_POSE_START_S)
    n = round(EE_END_S / ctrl.period)
    plan = {}
    pos_err, rot_err, ball = [], [], []
    cmd = None
    for k in range(n):
        t = k * ctrl.period
        if cmd is not None and not plan and t >= EE_START_S:
            p0 = cmd.hand_pose[1]
            x, y, z, w = p0[3:]
            q0 = np.array([w, x, y, z])
            turn = np.radians(-90.0)
            q1 = quat_mul(np.array([np.cos(turn / 2), 0.0, np.sin(turn / 2), 0.0]), q0)
            d = np.array([-0.3, 0.2, 0.9])
            goal = p0[:3] + 0.27 * d / np.linalg.norm(d)
            ctrl.send_ee("right", tuple(goal), (q1[1], q1[2], q1[3], q1[0]), EE_MOVE_S)
            plan = {"t0": t, "p0": p0[:3].copy(), "q0": q0, "p1": goal, "q1": q1}
        cmd = ctrl.step(plant.sensors())
        assert cmd.refused is None, cmd.refused
        plant.step(cmd)
        ball.append(float(np.linalg.norm(plant.state["ball"])) if t >= 2.0 else 0.0)
        if plan:
            s = min_jerk((t + ctrl.period - plan["t0"]) / EE_MOVE_S)
            p_ref = plan["p0"] + s * (plan["p1"] - plan["p0"])
            r_ref = quat_mat(slerp(plan["q0"], plan["q1"], s))
            p, r = hand()
            pos_err.append(float(np.linalg.norm(p - p_ref)))
            rot_err.append(rotation_error(r, r_ref))
    p, r = hand()
    return {
        "mode": cmd.mode,
        "task_mode": cmd.task_mode,
        "ee_pos_error_max_m": max(pos_err),
        "ee_rot_error_max_rad": max(rot_err),
        "ee_pos_error_final_m": float(np.linalg.norm(p - plan["p1"])),
        "ee_rot_error_final_rad": rotation_error(r, quat_mat(plan["q1"])),
        "ball_error_max_m": max(ball),
    }


@pytest.fixture(scope="module")
def ee_min_jerk_results() -> dict:
    mj, ours = bm.MujocoPlant("7dof", seed=0), OurSim("7dof")
    results = {"mujoco": ee_min_jerk(mj, MujocoHand(mj)), "ours": ee_min_jerk(ours, OurHand(ours))}
    print(f"ee-min-jerk: {results}")
    return results


def test_ee_min_jerk_in_mujoco_tracks_the_move_as_in_our_simulator(ee_min_jerk_results: dict):
    for name, r in ee_min_jerk_results.items():
        assert r["mode"] == "balancing" and r["task_mode"] == (False, True), (name, r)
        # Thesis 5.4.2.1: tracking error <= 0.01 m and 0.1 rad (final 0.007 m, 0.0277 rad).
        assert r["ee_rot_error_max_rad"] <= 0.1, (name, r)
        assert r["ball_error_max_m"] <= 0.02, (name, r)
    ours = ee_min_jerk_results["ours"]
    assert ours["ee_pos_error_max_m"] <= 0.01, ours


@pytest.mark.xfail(
    strict=True,
    reason="MuJoCo's joint friction sticks (frictionloss holds a joint at rest up to the Coulomb "
    "level), ours creeps (smoothed below 1 mm/s): the impedance's static error is larger there "
    "(docs/MUJOCO.md); a strict xfail, so that meeting it shows",
)
def test_ee_min_jerk_in_mujoco_meets_the_thesis_position_target(ee_min_jerk_results: dict):
    r = ee_min_jerk_results["mujoco"]
    assert r["ee_pos_error_max_m"] <= 0.01, r


# wb-base (6.4.2.3, Figs. 6.10-6.11) as the daemon runs it (plan.task = "wb-base"): the offline
# whole-body plan rolls the ball to [1, 1] m, the MPC (in the tick: deterministic) following it
# from 1 s after balancing starts. The plan leans about 10 deg per axis (14 deg of tilt), beyond
# the default supervisor.lean_limit_deg (8, which refuses the task): the limits are raised here,
# as the daemon's tests raise them (tests/daemon_wholebody.rs).
WB_OVERRIDES = {
    "plan.task": "wb-base",
    "plan.mpc_thread": False,
    "supervisor.lean_limit_deg": 18.0,
    "supervisor.estop_lean_deg": 20.0,
}
WB_END_S = 14.0


def wb_base(plant) -> dict:
    """wb-base on `plant` through ballbot.Controller: the modes it went through, the final ball
    error from [1, 1] m, the largest tilt (deg) and the largest arm joint excursion (rad)."""
    ctrl = ballbot.Controller(variant="7dof", overrides=WB_OVERRIDES)
    ctrl.send(request="balance")
    r = scripted_run(ctrl, plant, WB_END_S)
    tilt = np.degrees(np.arctan(np.hypot(np.tan(r["lean"][:, 0]), np.tan(r["lean"][:, 1]))))
    return {
        "modes": sorted(set(r["modes"])),
        "target_error_final_m": float(np.linalg.norm(r["ball"][-1] - np.array([1.0, 1.0]))),
        "tilt_max_deg": float(tilt.max()),
        "arm_max_rad": float(np.abs(r["arm"][r["t"] >= 2.0]).max()),
    }


def test_wb_base_with_the_mpc_in_mujoco_rolls_to_its_target_by_leaning_as_in_our_simulator():
    results = {"mujoco": wb_base(bm.MujocoPlant("7dof", seed=0)), "ours": wb_base(OurSim("7dof"))}
    print(f"wb-base: {results}")
    for name, r in results.items():
        # Never stopped: the plan is followed to its end, balancing throughout.
        assert r["modes"] == ["balancing", "transition"], (name, r)
        # As tests/wholebody_scenarios.rs asks of our simulator: within 0.05 m of [1, 1] m,
        # by leaning into the motion, the arms barely moving (6.4.2.3).
        assert r["target_error_final_m"] < 0.05, (name, r)
        assert r["tilt_max_deg"] > 3.0 and r["arm_max_rad"] < 0.2, (name, r)
