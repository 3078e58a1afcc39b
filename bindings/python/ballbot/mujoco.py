"""The CMU ballbot in MuJoCo, a physics engine this project did not write, as a plant for
``ballbot.Controller`` (optional extra ``ballbot[mujoco]``: the ``mujoco`` package).

The MJCF is built from the robot's URDF (``mjcf(variant)``), not from copied numbers: the
ball's, body's and arm links' masses, inertias and frames, the ball radius (the height of the
``ball_x`` joint) and the actuator limits (the joints' ``effort``) all come from it.

The modelling, against our simulator's (``crates/sim/DERIVATION.md``):

- **The ball** is a sphere body with a ball joint on a ``base`` that carries the ball centre's
  slides x, y and z (the base never rotates; the robot's weight rests on the contact). The sphere touches the floor plane through MuJoCo's
  frictional contact (elliptic cones, ``condim`` 6: sliding, torsional and rolling friction,
  each configurable), so it rolls by friction, not by a constraint, and can slip.
- **The body** hangs on the base at the ball's centre through the lean hinges of the URDF
  (``lean_x`` about y, ``lean_y`` about -x), then the ``yaw`` hinge: the frame between the lean
  hinges and the yaw hinge is the inverse-mouse-ball drive's (IMBD). The IMBD cannot yaw: its
  rollers do not turn the ball about the vertical and the floor holds the ball's spin, as in our
  model, where the IMBD has no yaw coordinate.
- **The drive** torques act equal and opposite between the ball and the IMBD: the drive's
  ``x`` torque about the IMBD's y axis, its ``y`` torque about its -x axis, on the ball and,
  reacted, on the IMBD body (applied each physics step as ``xfrc_applied``), so that their power
  is ``tau . theta_dot`` with ``theta_dot`` the ball's rotation relative to the IMBD about those
  axes (eq. 5.2: what the drive encoders measure, integrated here).
- **The yaw motor** is a torque actuator on the ``yaw`` hinge (body against IMBD), and each arm
  joint a torque actuator on its hinge, clamped to its ``effort`` (Table 4.3 for the 7-DOF arms),
  with the harmonic drive's friction of our simulator (``Sim.arm_friction``: Coulomb as
  ``frictionloss``, viscous as ``damping``; ``arm_friction=False`` leaves it out, and the 7-DOF
  arms' joint loops then go unstable within a second of balancing on noisy sensors: they
  rely on that friction's damping).
- **Payloads** held in the hands (``MujocoPlant.add_payload``) are point masses on the
  end-effector bodies (``ee_left``, ``ee_right``), as our simulator's ``Payload.point``: one held
  in both hands is two halves, one at each hand, and the object's closed loop between the hands
  is not modelled (``crates/sim/src/payload.rs``). They are attached by changing those bodies'
  mass (``model.body_mass``, then ``mj_setConst`` on a scratch ``MjData``), so that the robot
  grasps them at rest, with no impact.
- **The legs** are a constraint: deployed, equality constraints hold the base's slides and the
  lean hinges where they are. ``hold_arms()`` holds the arm joints the same way.
- **Sensors** are MuJoCo's state through our simulator's own sensor models
  (``ballbot.SensorModel``: Table A.1's noise, per-run bias and quantisation, the sampling
  periods and the latency): the IMU from the lean and yaw hinges, the drive encoders from the
  ball's rotation relative to the IMBD (integrated), the arm encoders, and the arm joints'
  torque sensors from their actuators' forces.

Physics runs at ``dt`` (default 1 ms) and the controller at its period: ``MujocoPlant.step(cmd)``
applies one command for one control period.
"""

import math
import xml.etree.ElementTree as ET

import numpy as np

import mujoco

from ._native import CMU_BALLBOT_2DOF_URDF, CMU_BALLBOT_7DOF_URDF, SensorModel

URDFS = {"7dof": CMU_BALLBOT_7DOF_URDF, "2dof": CMU_BALLBOT_2DOF_URDF}

def _floats(text, n=3):
    v = [float(x) for x in (text or " ".join(["0"] * n)).split()]
    return v


def _quat_rpy(rpy):
    """The quaternion (w, x, y, z) of URDF roll-pitch-yaw (fixed axes X, then Y, then Z)."""
    r, p, y = rpy
    cr, sr = math.cos(r / 2), math.sin(r / 2)
    cp, sp = math.cos(p / 2), math.sin(p / 2)
    cy, sy = math.cos(y / 2), math.sin(y / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def _rotate_inertia(full, quat):
    """The inertia ``full`` (ixx iyy izz ixy ixz iyz) of a frame rotated by ``quat`` (w, x, y, z),
    in the body's frame."""
    ixx, iyy, izz, ixy, ixz, iyz = full
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    w, x, y, z = quat
    rot = np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])
    i = rot @ inertia @ rot.T
    return [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]


def _fmt(v):
    return " ".join(repr(float(x)) for x in v)


class _Urdf:
    def __init__(self, text):
        root = ET.fromstring(text)
        self.links = {l.get("name"): l for l in root.findall("link")}
        self.joints = {j.get("name"): j for j in root.findall("joint")}
        self.children = {}
        for j in root.findall("joint"):
            self.children.setdefault(j.find("parent").get("link"), []).append(j)

    def origin(self, el):
        o = el.find("origin") if el is not None else None
        if o is None:
            return [0.0] * 3, (1.0, 0.0, 0.0, 0.0)
        return _floats(o.get("xyz")), _quat_rpy(_floats(o.get("rpy")))

    def inertial(self, link):
        i = self.links[link].find("inertial")
        if i is None:
            return None
        pos, quat = self.origin(i)
        m = float(i.find("mass").get("value"))
        t = i.find("inertia")
        full = [float(t.get(k, "0")) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")]
        return m, pos, quat, full


def mjcf(variant="7dof", friction=(1.0, 0.005, 0.0001), floor_slope=(0.0, 0.0)):
    """The MJCF of the robot of ``variant`` built from its URDF: ``friction`` is the ball-floor
    contact's (sliding, torsional, rolling) coefficients; ``floor_slope`` the floor's descent
    toward +x and +y (rad), as gravity tilted in the floor's frame."""
    u = _Urdf(URDFS[variant])
    r = _floats(u.joints["ball_x"].find("origin").get("xyz"))[2]
    ball = u.inertial("ball")
    g = 9.81
    gx, gy = g * math.sin(floor_slope[0]), g * math.sin(floor_slope[1])
    gz = -math.sqrt(max(g * g - gx * gx - gy * gy, 0.0))
    out = [
        f'<mujoco model="cmu_ballbot_{variant}">',
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="0.001" gravity="{gx!r} {gy!r} {gz!r}" cone="elliptic" impratio="10" integrator="implicitfast"/>',
        "  <worldbody>",
        f'    <geom name="floor" type="plane" size="50 50 0.1" condim="6" friction="{_fmt(friction)}"/>',
        f'    <body name="base" pos="0 0 {r!r}">',
        '      <joint name="ball_x" type="slide" axis="1 0 0"/>',
        '      <joint name="ball_y" type="slide" axis="0 1 0"/>',
        '      <joint name="ball_z" type="slide" axis="0 0 1"/>',
        '      <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>',
        '      <body name="ball">',
        '        <joint name="ball_rotation" type="ball"/>',
        f'        <inertial pos="{_fmt(ball[1])}" mass="{ball[0]!r}" fullinertia="{_fmt(ball[3])}"/>',
        f'        <geom name="ball" type="sphere" size="{r!r}" condim="6" friction="{_fmt(friction)}" rgba="0.75 0.15 0.1 1" mass="0"/>',
        "      </body>",
    ]
    actuators = []
    indent = "      "

    def body(link, joint, depth):
        nonlocal out
        pad = indent + "  " * depth
        pos, quat = u.origin(joint)
        out.append(f'{pad}<body name="{link}" pos="{_fmt(pos)}" quat="{_fmt(quat)}">')
        jtype = joint.get("type")
        if jtype in ("revolute", "continuous"):
            axis = _floats(joint.find("axis").get("xyz"))
            lim = joint.find("limit")
            rng = ""
            if jtype == "revolute" and lim is not None and joint.get("name") not in ("lean_x", "lean_y"):
                rng = f' range="{lim.get("lower")} {lim.get("upper")}" limited="true"'
            out.append(f'{pad}  <joint name="{joint.get("name")}" type="hinge" axis="{_fmt(axis)}"{rng}/>')
            effort = float(lim.get("effort", "0")) if lim is not None else 0.0
            if effort > 0:
                actuators.append(
                    f'    <motor name="{joint.get("name")}" joint="{joint.get("name")}" ctrlrange="{-effort!r} {effort!r}" ctrllimited="true"/>'
                )
        elif jtype == "fixed":
            pass
        else:
            raise ValueError(f"joint {joint.get('name')}: type {jtype} is not modelled")
        inertial = u.inertial(link)
        if inertial is not None and inertial[0] > 0:
            m, ipos, iquat, full = inertial
            out.append(f'{pad}  <inertial pos="{_fmt(ipos)}" mass="{m!r}" fullinertia="{_fmt(_rotate_inertia(full, iquat))}"/>')
        elif jtype != "fixed":
            # A massless link between two joints (the URDF's): MuJoCo wants some mass on it.
            out.append(f'{pad}  <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>')
        else:
            out.append(f'{pad}  <site name="{link}" size="0.01"/>')
        if link == "body":
            out.append(f'{pad}  <geom type="cylinder" size="0.184 0.855" pos="0 0 0.855" contype="0" conaffinity="0" mass="0" rgba="0.9 0.9 0.9 1"/>')
        for child in u.children.get(link, []):
            body(child.find("child").get("link"), child, depth + 1)
        out.append(f"{pad}</body>")

    lean = u.joints["lean_x"]
    body("lean_x_link", lean, 0)
    out += ["    </body>", "  </worldbody>", "  <equality>"]
    for name in ("ball_x", "ball_y", "lean_x", "lean_y"):
        out.append(f'    <joint name="legs_{name}" joint1="{name}" polycoef="0 0 0 0 0" active="false"/>')
    for name in u.joints:
        if name.startswith(("left_j", "right_j")):
            out.append(f'    <joint name="hold_{name}" joint1="{name}" polycoef="0 0 0 0 0" active="false"/>')
    out += ["  </equality>", "  <actuator>"] + actuators + ["  </actuator>", "</mujoco>"]
    return "\n".join(out)


class MujocoPlant:
    """The ballbot of ``variant`` in MuJoCo, standing on its legs, stepped one control period
    at a time by ``ballbot.Controller`` commands.

    ``MujocoPlant(variant="7dof", period=0.002, dt=0.001, seed=0, noise=True,
    friction=(1.0, 0.005, 0.0001), floor_slope=(0, 0))``. ``sensors()`` returns the dict
    ``Controller.step`` takes; ``step(command)`` applies a ``Command`` for one period;
    ``push(force, duration, height)`` pushes the body horizontally (N, s, m above the ball's
    centre); ``add_payload(mass, where)`` and ``remove_payload(where)`` put a point mass in the
    hands and take it away; ``state`` holds the ball position and the lean."""

    def __init__(self, variant="7dof", period=0.002, dt=0.001, seed=0, noise=True, friction=(1.0, 0.005, 0.0001), floor_slope=(0.0, 0.0), arm_friction=True):
        self.variant = variant
        self.xml = mjcf(variant, friction, floor_slope)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.model.opt.timestep = dt
        self.data = mujoco.MjData(self.model)
        self.dt = dt
        self.substeps = max(1, round(period / dt))
        self.sensor_model = SensorModel(variant, seed, noise)
        m = self.model
        jid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)
        bid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)
        self.q = {n: m.jnt_qposadr[jid(n)] for n in ("ball_x", "ball_y", "lean_x", "lean_y", "yaw")}
        self.v = {n: m.jnt_dofadr[jid(n)] for n in ("ball_x", "ball_y", "lean_x", "lean_y", "yaw")}
        self.ball_body, self.imbd_body, self.main_body = bid("ball"), bid("lean_y_link"), bid("body")
        self.ball_dof = m.jnt_dofadr[jid("ball_rotation")]
        u = _Urdf(URDFS[variant])
        self.r = _floats(u.joints["ball_x"].find("origin").get("xyz"))[2]
        drive_force = float(u.joints["ball_x"].find("limit").get("effort"))
        self.drive_limit = drive_force * self.r
        arm_joints = [j for j in u.joints if j.startswith(("left_j", "right_j"))]
        self.arm_joints = sorted(arm_joints, key=lambda n: (n.startswith("right"), int(n.split("_j")[1])))
        self.arm_q = [m.jnt_qposadr[jid(n)] for n in self.arm_joints]
        self.arm_v = [m.jnt_dofadr[jid(n)] for n in self.arm_joints]
        if arm_friction:
            # The harmonic drives' friction, our simulator's (its Coulomb part as MuJoCo's
            # frictionloss, its viscous part as damping): the arms' joint loops need it.
            from ._native import Sim

            for dof, (coulomb, viscous) in zip(self.arm_v, Sim(variant).arm_friction):
                m.dof_frictionloss[dof] = coulomb
                m.dof_damping[dof] = viscous
        act = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n)
        self.yaw_act = act("yaw")
        self.arm_act = [act(n) for n in self.arm_joints]
        self.legs_eq = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, f"legs_{n}") for n in ("ball_x", "ball_y", "lean_x", "lean_y")]
        self.theta = np.zeros(2)
        self.push_force = np.zeros(3)
        self.push_height = 1.0
        self.push_until = -1.0
        mujoco.mj_forward(m, self.data)
        self.legs_deployed = False
        self.deploy_legs()

    @property
    def t(self):
        return self.data.time

    def deploy_legs(self):
        for e, name in zip(self.legs_eq, ("ball_x", "ball_y", "lean_x", "lean_y")):
            self.model.eq_data[e, 0] = self.data.qpos[self.q[name]]
            self.data.eq_active[e] = 1
        self.legs_deployed = True

    def retract_legs(self):
        for e in self.legs_eq:
            self.data.eq_active[e] = 0
        self.legs_deployed = False

    def hold_arms(self, held=True):
        """Hold every arm joint where it is (equality constraints), or free them: an arm whose
        joints are held, as its joint controllers hold it, for comparisons of the base's dynamics."""
        m = self.model
        for name, q in zip(self.arm_joints, self.arm_q):
            e = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, f"hold_{name}")
            m.eq_data[e, 0] = self.data.qpos[q]
            self.data.eq_active[e] = int(held)

    HANDS = {"left_hand": ("ee_left",), "right_hand": ("ee_right",), "both_hands": ("ee_left", "ee_right")}

    def add_payload(self, mass: float, where: str = "both_hands") -> None:
        """Attach (or replace) a point mass of ``mass`` kg held at ``where``: ``"both_hands"`` (half
        at each end-effector frame), ``"left_hand"`` or ``"right_hand"``, as our simulator's
        ``Sim.add_payload(where, mass)``; the hands' bodies are massless in both URDFs, and what a
        hand holds is replaced (our simulator's attachments add up). ``ValueError`` for a mass
        not positive and finite or an unknown ``where``."""
        if not (math.isfinite(mass) and mass > 0.0):
            raise ValueError(f"payload mass {mass} must be positive and finite")
        self._set_hand_masses(where, mass)

    def remove_payload(self, where: str = "both_hands") -> None:
        """Take away the payload held at ``where``."""
        self._set_hand_masses(where, 0.0)

    def payload(self, where: str = "both_hands") -> float:
        """The mass held at ``where`` (kg)."""
        return float(sum(self.model.body_mass[self._hand_body(n)] for n in self._hands(where)))

    def _hands(self, where: str) -> tuple:
        if where not in self.HANDS:
            raise ValueError(f"unknown payload site {where!r}: {', '.join(self.HANDS)}")
        return self.HANDS[where]

    def _hand_body(self, name: str) -> int:
        return mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)

    def _set_hand_masses(self, where: str, mass: float) -> None:
        m = self.model
        hands = self._hands(where)
        for name in hands:
            b = self._hand_body(name)
            # A point at the frame's origin (the compiler gives a massless body no inertial frame
            # of its own).
            m.body_mass[b] = mass / len(hands)
            m.body_ipos[b] = 0.0
            m.body_iquat[b] = (1.0, 0.0, 0.0, 0.0)
            m.body_inertia[b] = 0.0
        # The derived constants (subtree masses, the constraint solver's weights) at qpos0, on a
        # scratch MjData: mj_setConst overwrites the state of the one it is given.
        mujoco.mj_setConst(m, mujoco.MjData(m))
        mujoco.mj_forward(m, self.data)

    def _imbd_axes(self):
        R = self.data.xmat[self.imbd_body].reshape(3, 3)
        return R[:, 0], R[:, 1]

    def _theta_dot(self):
        e_x, e_y = self._imbd_axes()
        w_ball = self.data.cvel[self.ball_body][:3]
        w_imbd = self.data.cvel[self.imbd_body][:3]
        rel = w_ball - w_imbd
        return np.array([rel @ e_y, -(rel @ e_x)])

    def push(self, force, duration, height=1.0):
        """A horizontal force (N, world x and y) on the body at ``height`` above the ball's
        centre, for ``duration`` s from now."""
        self.push_force = np.array([force[0], force[1], 0.0])
        self.push_height = height
        self.push_until = self.data.time + duration

    def step(self, command):
        """Apply ``command`` (a ``ballbot.Command``) for one control period."""
        if command.legs == "deploy" and not self.legs_deployed:
            self.deploy_legs()
        elif command.legs == "retract" and self.legs_deployed:
            self.retract_legs()
        d = self.data
        tau = np.clip(command.drive, -self.drive_limit, self.drive_limit)
        d.ctrl[self.yaw_act] = command.yaw
        for a, t in zip(self.arm_act, command.arm):
            d.ctrl[a] = t
        for _ in range(self.substeps):
            e_x, e_y = self._imbd_axes()
            torque = tau[0] * e_y - tau[1] * e_x
            d.xfrc_applied[:] = 0.0
            d.xfrc_applied[self.ball_body, 3:] = torque
            d.xfrc_applied[self.imbd_body, 3:] = -torque
            if d.time < self.push_until - 1e-12:
                # The push's force at its point: the force and its moment about the body's COM.
                at = d.xpos[self.imbd_body] + d.xmat[self.imbd_body].reshape(3, 3)[:, 2] * self.push_height
                d.xfrc_applied[self.main_body, :3] = self.push_force
                d.xfrc_applied[self.main_body, 3:] = np.cross(at - d.xipos[self.main_body], self.push_force)
            before = self._theta_dot()
            mujoco.mj_step(self.model, d)
            self.theta += 0.5 * (before + self._theta_dot()) * self.dt

    def sensors(self):
        """The readings ``Controller.step`` takes, through the simulator's sensor models."""
        d = self.data
        names = ("ball_x", "ball_y", "lean_x", "lean_y", "yaw")
        q = np.array([d.qpos[self.q[n]] for n in names] + [d.qpos[a] for a in self.arm_q])
        v = np.array([d.qvel[self.v[n]] for n in names] + [d.qvel[a] for a in self.arm_v])
        torque = np.array([d.actuator_force[a] for a in self.arm_act])
        s = self.sensor_model.sample(d.time, q, v, self.theta.copy(), torque)
        names = ("t", "lean", "yaw", "rate", "ball_angle", "arm_position", "arm_position_incremental", "arm_torque")
        out = {n: getattr(s, n) for n in names}
        out["legs_deployed"] = self.legs_deployed
        return out

    @property
    def state(self):
        """Ball position (m), lean (rad), yaw (rad), from the true state."""
        d = self.data
        return {
            "t": d.time,
            "ball": np.array([d.qpos[self.q["ball_x"]], d.qpos[self.q["ball_y"]]]),
            "lean": np.array([d.qpos[self.q["lean_x"]], d.qpos[self.q["lean_y"]]]),
            "yaw": float(d.qpos[self.q["yaw"]]),
        }
