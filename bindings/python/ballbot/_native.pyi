"""Type stubs of the native extension ``ballbot._native`` (re-exported by ``ballbot``): the
robot model (``Model``), the simulator (``Sim``) and the scenario runner (``scenario_*``, wrapped
by ``ballbot.scenario``).

Array arguments: ``q``, ``v``, ``a``, ``tau`` are 1-D arrays of length ``nv``: a float64 numpy
array is read in place (a strided view is gathered once), and any other array-like (a list, a
tuple, an integer or float32 array) is converted as ``np.asarray(x, dtype=np.float64)`` converts
it; what numpy cannot convert to a 1-D float64 array raises ``TypeError``; a wrong length raises :class:`ModelError` (a
``ValueError``) naming the argument, its length and the expected one. NaN or inf entries are not
checked: they propagate into the results. Every call returns a new array (C-ordered).

Conventions: SI units; one coordinate per moving joint, so ``nq == nv`` and a continuous joint
is a single angle (Pinocchio uses ``(cos, sin)`` and has ``nq > nv``); joints in depth-first
URDF order (``Model.joint_names``); spatial vectors and Jacobians ``[linear; angular]``; frame
Jacobians LOCAL_WORLD_ALIGNED (frame origin, world axes); centroidal quantities ``[l; k]``
with the angular momentum about the centre of mass; the fixed root link counts in neither the
mass nor the COM.
"""

from os import PathLike
from typing import Any, Callable, Dict, List, Optional, Protocol, Tuple, Union, final

import numpy as np
import numpy.typing as npt

# The names the extension module exports (PyO3 writes its __all__).
__all__ = [
    "Model",
    "ModelError",
    "UrdfWarning",
    "UnknownFrameError",
    "SensorModel",
    "Sim",
    "SimState",
    "Sensors",
    "SimError",
    "FallenError",
    "SimUnknownFrameError",
    "scenario_run",
    "scenario_list",
    "scenario_describe",
    "sweep_run_row",
    "SweepPlan",
    "ScenarioError",
    "ResidualObserver",
    "TaskSpaceImpedance",
    "Client",
    "Controller",
    "Command",
    "plan",
    "PlanError",
    "__version__",
    "CMU_BALLBOT_7DOF_URDF",
    "CMU_BALLBOT_2DOF_URDF",
]

_F64 = npt.NDArray[np.float64]
_Frame = Union[str, int]
# "LOCAL", "WORLD" or "LOCAL_WORLD_ALIGNED" in any case, a ballbot.ReferenceFrame (a str), or
# None for LOCAL_WORLD_ALIGNED.
_Reference = Optional[str]

class _TqdmLike(Protocol):
    def update(self, n: Any = ...) -> Any: ...

# See ballbot._progress: None/False silent, True a tqdm bar or stderr lines, a callable
# progress(done, total), or a tqdm-like object with update(n).
_Progress = Union[None, bool, Callable[[Any, Any], Any], _TqdmLike]

__version__: str
CMU_BALLBOT_7DOF_URDF: str
"""Text of robots/cmu_ballbot_7dof.urdf embedded at build time."""
CMU_BALLBOT_2DOF_URDF: str
"""Text of robots/cmu_ballbot_2dof.urdf embedded at build time."""

class ModelError(ValueError):
    """Invalid URDF or invalid algorithm input; the message names the link, joint, frame or
    argument at fault (the Rust model's error text)."""

class UnknownFrameError(ModelError, KeyError):
    """No frame of this name (or index); both a ModelError and a KeyError."""

class UrdfWarning(RuntimeWarning):
    """A URDF defect the lenient loader accepted (an invalid link inertia within the tolerance,
    or on a link welded to the fixed root); the message names the link, the defect and by how
    much. ``strict=True`` raises ModelError instead."""

class SimError(ValueError):
    """A simulator call was rejected: non-finite or wrong-length input (the message names the
    argument, its length and the expected one), unknown attachment, non-physical payload, bad
    configuration or event. The simulator is left as it was before the call."""

class FallenError(SimError):
    """``Sim.step`` after the robot fell; ``Sim.reset`` first. The state stays at the fall."""

class SimUnknownFrameError(SimError, UnknownFrameError):
    """No frame of this name in the simulated robot (``push``): a SimError, an
    UnknownFrameError and so a KeyError."""

class ScenarioError(ValueError):
    """A scenario could not be run: unknown scenario (the message lists them), unknown
    override key (the message names it and lists the valid keys), a value of the wrong type or
    outside its physical range (named, with the range), or a simulator, controller, log or
    plot failure. A fall is not an error: it is the metric ``fell``."""

def scenario_run(
    name: str,
    *,
    mcap: Optional[Union[str, "PathLike[str]"]] = None,
    plot: Optional[Union[str, "PathLike[str]"]] = None,
    progress: _Progress = None,
    **overrides: Union[bool, int, float, str],
) -> Dict[str, Any]:
    """Run a scenario (see ``ballbot.scenario.run``): a dict of ``name``, ``metrics``
    (str -> float or bool), ``series`` (str -> float64 array) and ``params`` (str -> str)."""

def scenario_list() -> List[str]:
    """Names of the scenarios, in catalogue order."""

@final
class SweepPlan:
    """A sweep's plan and journal, opened on its table ``out`` (see ``ballbot.scenario.sweep``):
    the rows still to run after a resume, each finished row journalled as it arrives, then the
    table, the PNG and the rows."""

    def __new__(
        cls,
        name: str,
        out: Union[str, "PathLike[str]"],
        *,
        grid: Optional[Dict[str, List[Any]]] = None,
        random: Optional[Dict[str, Tuple[float, float]]] = None,
        points: Optional[int] = None,
        design_seed: int = 0,
        seeds: int = 10,
        fixed: Optional[Dict[str, Any]] = None,
    ) -> "SweepPlan": ...
    @staticmethod
    def from_spec(spec: str, out: Union[str, "PathLike[str]"]) -> "SweepPlan":
        """The sweep described by ``spec`` (its JSON identity, :attr:`spec`) on table ``out``."""
    @property
    def spec(self) -> str:
        """The sweep's identity as JSON (the journal's first line)."""
    @property
    def scenario(self) -> str: ...
    @property
    def total(self) -> int:
        """Rows in all."""
    @property
    def done(self) -> int:
        """Rows finished, resumed ones included."""
    def todo(self) -> List[Tuple[int, List[str], int]]:
        """The rows still to run: (index, ``key=value`` overrides, seed)."""
    def record(self, index: int, metrics: Dict[str, Union[float, bool]]) -> None:
        """Journal the finished row ``index`` (what :func:`sweep_run_row` returned)."""
    def run_local(self, jobs: int = 0, progress: _Progress = None) -> None:
        """Run the rows still to run on ``jobs`` threads (0: every core); ``progress`` is told
        the rows done (an exception it raises stops the sweep and propagates)."""
    def finish(self, heatmap: Optional[str] = None) -> List[Dict[str, Any]]:
        """Write the table (and the PNG of ``heatmap``) and return the rows in row order."""

def sweep_run_row(scenario: str, overrides: List[str], seed: int) -> Dict[str, Union[float, bool]]:
    """The metrics of one sweep row, by the local backend's row runner."""

def scenario_describe(name: str) -> Dict[str, Any]:
    """A scenario's thesis section, summary, target and parameters (see
    ``ballbot.scenario.describe``)."""

@final
class Model:
    """A robot model (kinematic tree of a URDF) and its reusable algorithm workspace.

    Every method reuses one workspace, so a Model must not be called from several threads at
    once: use :meth:`copy` for one per thread.
    """

    @staticmethod
    def from_urdf(path: Union[str, "PathLike[str]"], strict: bool = False) -> "Model":
        """Load a URDF file. Raises ModelError naming the offending link or joint (unreadable
        file, malformed XML, unsupported joint type, missing <limit>, bad inertia, cycle, ...).
        Lenient by default: a link inertia invalid by at most max(1e-6 kg m^2, 1e-6 * the sum
        of its principal moments), or by any amount on a link welded to the fixed root, loads
        as given with a :class:`UrdfWarning` per defect; ``strict=True`` raises ModelError."""
    @staticmethod
    def from_urdf_string(text: str, strict: bool = False) -> "Model":
        """Load URDF text. Raises ModelError naming the offending element; ``strict`` as for
        :meth:`from_urdf`."""
    @staticmethod
    def cmu_ballbot(variant: str = "7dof") -> "Model":
        """The CMU ballbot embedded in the package: ``"7dof"`` (nv 19: ball x/y, lean x/y,
        yaw, two 7-DOF arms) or ``"2dof"`` (nv 9). ValueError for another variant."""
    def copy(self) -> "Model":
        """An independent copy with its own workspace."""
    def __copy__(self) -> "Model": ...
    def __deepcopy__(self, memo: object) -> "Model": ...

    @property
    def name(self) -> str:
        """Robot name from ``<robot name=...>``."""
    @property
    def root_link(self) -> str:
        """Root link, fixed to the world."""
    @property
    def nq(self) -> int:
        """Number of position coordinates (== nv)."""
    @property
    def nv(self) -> int:
        """Number of velocity coordinates."""
    @property
    def nframes(self) -> int:
        """Number of frames (every URDF link and joint)."""
    @property
    def joint_names(self) -> List[str]:
        """Moving joints in coordinate order."""
    @property
    def joint_types(self) -> List[str]:
        """"revolute", "continuous" or "prismatic" per coordinate."""
    @property
    def frame_names(self) -> List[str]:
        """All frames in index order: every URDF link and joint (a link wins a name clash)."""
    @property
    def total_mass(self) -> float:
        """Mass of the moving bodies, kg."""
    @property
    def gravity_vector(self) -> _F64:
        """Gravity acceleration in the world, shape (3,), m/s^2 (default [0, 0, -9.81])."""
    @gravity_vector.setter
    def gravity_vector(self, g: _F64) -> None: ...
    @property
    def lower_limits(self) -> _F64:
        """Lower position limits, shape (nv,), rad or m (-inf for continuous joints)."""
    @property
    def upper_limits(self) -> _F64:
        """Upper position limits, shape (nv,), rad or m (+inf for continuous joints)."""
    @property
    def effort_limits(self) -> _F64:
        """Effort limits, shape (nv,), N m or N."""
    @property
    def velocity_limits(self) -> _F64:
        """Velocity limits, shape (nv,), rad/s or m/s."""

    def frame_id(self, name: str) -> int:
        """Index of a frame (usable instead of its name). UnknownFrameError if none."""
    def joint_index(self, name: str) -> int:
        """Coordinate index of a moving joint. KeyError if none."""

    def fk(self, q: _F64) -> Dict[str, _F64]:
        """Forward kinematics: frame name -> 4x4 world pose ``[[R, p], [0, 1]]`` (p in m)."""
    def frame_poses(self, q: _F64) -> _F64:
        """World poses of all frames, shape (nframes, 4, 4), in ``frame_names`` order."""
    def frame_pose(self, q: _F64, frame: _Frame) -> _F64:
        """World pose of one frame (name or index), 4x4. UnknownFrameError if unknown."""
    def frame_jacobian(self, q: _F64, frame: _Frame, reference: _Reference = "LOCAL_WORLD_ALIGNED") -> _F64:
        """Frame Jacobian, shape (6, nv), rows [linear; angular] per unit joint rate, in
        ``reference``: LOCAL_WORLD_ALIGNED (default) frame origin velocity (m/s) and angular
        velocity (rad/s) in world axes; WORLD the spatial velocity (linear part at the world
        origin, ``v_p + p x w``); LOCAL both in the frame's axes (Pinocchio's
        ``computeFrameJacobian``)."""
    def frame_bias_acceleration(
        self, q: _F64, v: _F64, frame: _Frame, reference: _Reference = "LOCAL_WORLD_ALIGNED"
    ) -> _F64:
        """The frame's acceleration at zero joint acceleration, ``dJ/dt v``, shape (6,):
        LOCAL_WORLD_ALIGNED (default) the classical acceleration of the frame origin (m/s^2) and
        the angular acceleration (rad/s^2) in world axes; WORLD and LOCAL the spatial
        acceleration. The full acceleration is ``J a + dJ/dt v`` in the same frame."""
    def frame_jacobian_time_variation(
        self, q: _F64, v: _F64, frame: _Frame, reference: _Reference = "LOCAL_WORLD_ALIGNED"
    ) -> _F64:
        """``dJ/dt``, shape (6, nv), of the frame Jacobian in ``reference`` (Pinocchio's
        ``computeJointJacobiansTimeVariation`` + ``getFrameJacobianTimeVariation``);
        ``dJ/dt @ v`` is ``frame_bias_acceleration``."""
    def rnea(self, q: _F64, v: _F64, a: _F64) -> _F64:
        """Inverse dynamics ``M(q) a + C(q, v) v + g(q)``, shape (nv,), N m or N."""
    def crba(self, q: _F64) -> _F64:
        """Mass matrix ``M(q)``, shape (nv, nv), full and symmetric (Pinocchio: upper
        triangle only)."""
    def aba(self, q: _F64, v: _F64, tau: _F64) -> _F64:
        """Forward dynamics: joint accelerations, shape (nv,)."""
    def gravity(self, q: _F64) -> _F64:
        """Generalized gravity ``g(q)``, shape (nv,) (the vector itself: ``gravity_vector``)."""
    def nonlinear_effects(self, q: _F64, v: _F64) -> _F64:
        """``C(q, v) v + g(q)``, shape (nv,)."""
    def coriolis_matrix(self, q: _F64, v: _F64) -> _F64:
        """Coriolis matrix ``C(q, v)``, shape (nv, nv), with ``dM/dt = C + C^T``."""
    def com(self, q: _F64) -> _F64:
        """Centre of mass in the world, shape (3,), m."""
    def com_velocity(self, q: _F64, v: _F64) -> _F64:
        """Velocity of the centre of mass, shape (3,), m/s."""
    def com_jacobian(self, q: _F64) -> _F64:
        """COM Jacobian, shape (3, nv)."""
    def centroidal_momentum_matrix(self, q: _F64) -> _F64:
        """Centroidal momentum matrix ``A(q)``, shape (6, nv): ``[l; k] = A v``, k about the
        COM, world axes (Pinocchio's ``ccrba`` / ``data.Ag``)."""
    def centroidal_momentum(self, q: _F64, v: _F64) -> _F64:
        """``h = A(q) v = [l; k]``, shape (6,), kg m/s and kg m^2/s."""
    def centroidal_momentum_time_variation(self, q: _F64, v: _F64) -> _F64:
        """``dA/dt v = [dl/dt; dk/dt]`` at zero joint acceleration, shape (6,)."""

_Where = str
"""Payload attachment: "left_hand", "right_hand", "both_hands" (half at each hand) or
"forearms" (a plank, half on each forearm); "left", "right", "both" also work."""

@final
class SimState:
    """Snapshot of the simulated state (later steps do not change it).

    ``q``/``v`` order (SPEC.md section 3, ``Sim.joint_names``): ``q[0:2]`` ball position x, y
    (m); ``q[2]``, ``q[3]`` body lean about x, y (rad); ``q[4]`` yaw (rad); then the left arm
    joints, then the right arm joints.
    """

    @property
    def t(self) -> float:
        """Simulated time (s)."""
    @property
    def q(self) -> _F64:
        """Coordinates, shape (nv,)."""
    @property
    def v(self) -> _F64:
        """Velocities, shape (nv,)."""
    @property
    def theta(self) -> _F64:
        """Ball angles relative to the body (drive encoders' truth), shape (2,), rad."""
    @property
    def fell(self) -> bool:
        """True once the tilt passed ``Sim.fall_angle`` with the legs up."""
    @property
    def fall_time(self) -> Optional[float]:
        """Time of the fall (s), or None."""
    @property
    def legs_deployed(self) -> bool:
        """True while the legs hold the ball and body still."""
    @property
    def work_actuators(self) -> float:
        """Work of the actuators since the reset (J)."""
    @property
    def work_external(self) -> float:
        """Work of the pushes since the reset (J)."""
    @property
    def dissipated(self) -> float:
        """Energy dissipated by joint friction since the reset (J)."""

@final
class Sensors:
    """What the controller sees this tick: readings with bias, noise, quantisation, sampling
    and latency (exact with ``noise=False``). Arm arrays have length ``2 * arm_dof``, left arm
    first."""

    @property
    def t(self) -> float:
        """Time the readings were taken (s)."""
    @property
    def lean(self) -> _F64:
        """IMU lean x, lean y, shape (2,), rad."""
    @property
    def yaw(self) -> float:
        """IMU yaw, rad."""
    @property
    def rate(self) -> _F64:
        """IMU rates of lean x, lean y, yaw, shape (3,), rad/s."""
    @property
    def ball_angle(self) -> _F64:
        """Drive encoders: ball angles relative to the body, shape (2,), rad."""
    @property
    def arm_position(self) -> _F64:
        """Arm absolute encoders, shape (2 * arm_dof,), rad."""
    @property
    def arm_position_incremental(self) -> _F64:
        """Arm incremental encoders scaled to the joint, shape (2 * arm_dof,), rad."""
    @property
    def arm_torque(self) -> _F64:
        """Arm joint torque sensors, shape (2 * arm_dof,), N m."""

@final
class Sim:
    """The CMU ballbot simulator (crates/sim): rolling ball, body lean and yaw, both arms,
    actuators with limits, lag and friction, noisy sensors, payloads, pushes, legs, falls.

    ``noise=False`` is the exact configuration: no sensor noise, bias, quantisation or
    latency, frictionless joints, fall detection off (``fall_angle`` pi). Same configuration,
    seed and inputs: bit-identical runs. Arrays are 1-D array-likes, converted as
    ``np.asarray(x, dtype=np.float64)`` converts them (what it cannot make 1-D float64 raises
    TypeError); a wrong length or a NaN raises SimError naming the argument, and a
    rejected call leaves the simulator untouched.
    """

    def __new__(
        cls,
        variant: str = "7dof",
        seed: int = 0,
        dt: float = 0.001,
        noise: bool = True,
        *,
        integrator: str = "rk4",
        fall_angle: Optional[float] = None,
    ) -> "Sim":
        """``variant`` "7dof" (nv 19, nu 17) or "2dof" (nv 9, nu 7); ``dt`` in (0, 0.01] s;
        ``integrator`` "rk4" or "semi_implicit_euler"; ``fall_angle`` in rad (default 20 deg,
        pi with ``noise=False``). SimError for a bad value."""
    def copy(self) -> "Sim":
        """An independent copy in the same state (it then runs identically)."""
    def __copy__(self) -> "Sim": ...
    def __deepcopy__(self, memo: object) -> "Sim": ...

    @property
    def variant(self) -> str: ...
    @property
    def seed(self) -> int: ...
    @property
    def dt(self) -> float:
        """Integration step (s)."""
    @property
    def noise(self) -> bool: ...
    @property
    def integrator(self) -> str:
        """"rk4" or "semi_implicit_euler"."""
    @property
    def fall_angle(self) -> float:
        """Tilt (rad) past which the robot has fallen."""
    @property
    def nq(self) -> int:
        """Number of coordinates (19 or 9; == nv)."""
    @property
    def nv(self) -> int: ...
    @property
    def nu(self) -> int:
        """Number of inputs (17 or 7): ball x, ball y, yaw, left arm, right arm."""
    @property
    def arm_dof(self) -> int:
        """Joints per arm (7 or 2)."""
    @property
    def ball_radius(self) -> float:
        """Ball radius (m)."""
    @property
    def joint_names(self) -> List[str]:
        """Coordinates in q/v order: ball_x, ball_y, lean_x, lean_y, yaw, left_j*, right_j*."""
    @property
    def input_names(self) -> List[str]:
        """Inputs in u order: ball_x, ball_y (drive torques), yaw, left_j*, right_j*."""
    @property
    def t(self) -> float:
        """Simulated time (s)."""
    @property
    def state(self) -> SimState:
        """The current state (a new snapshot)."""
    @property
    def sensors(self) -> Sensors:
        """This tick's sensor readings (a new snapshot)."""
    @property
    def applied_torques(self) -> _F64:
        """Mean torque each actuator applied over the last step, shape (nu,), N m."""
    @property
    def payload_mass(self) -> float:
        """Total mass of the payloads held (kg)."""

    def reset(self, q: Optional[_F64] = None, v: Optional[_F64] = None) -> SimState:
        """Back to t = 0 at (q, v) (zeros when omitted): payloads and pushes removed, legs
        retracted, scheduled events rewound, noise re-seeded; ``set_locked`` locks stay."""
    def step(self, u: Optional[_F64] = None) -> SimState:
        """One step with torques ``u`` (shape (nu,), zeros when omitted); returns the state.
        SimError for a bad ``u``, FallenError after a fall."""
    def energy(self) -> float:
        """Kinetic (with the ball's rolling inertia) plus gravitational energy (J)."""
    def forward_dynamics(self, q: _F64, v: _F64, tau: _F64) -> _F64:
        """Accelerations, shape (nv,), with ``tau`` (nu,) applied directly (no limits, lag,
        friction); the state is not changed."""
    def add_payload(
        self,
        where: _Where,
        mass: float,
        com: Optional[_F64] = None,
        inertia: Optional[_F64] = None,
    ) -> None:
        """Attach (or replace) a payload: ``mass`` kg, ``com`` (3,) m in the holding frame,
        ``inertia`` (3, 3) kg m^2 about the COM (default: a point mass at the frame origin)."""
    def remove_payload(self, where: _Where) -> bool:
        """Remove the payload at ``where``; whether there was one."""
    def set_payload_mass(self, where: _Where, mass: float) -> None:
        """New mass of the payload at ``where``, same shape. SimError if none is held."""
    def payload(self, where: _Where) -> Optional[float]:
        """Mass of the payload at ``where`` (kg), or None."""
    def push(self, frame: str, wrench: _F64, duration: float) -> None:
        """Wrench ``[force; moment]`` (6,), world axes, at the origin of ``frame``, for
        ``duration`` s from now. SimUnknownFrameError (a KeyError) for an unknown frame."""
    @property
    def arm_friction(self) -> List[tuple[float, float]]:
        """The arm joints' friction (Coulomb N m, viscous N m s/rad), first arm joint first."""
    def deploy_legs(self) -> None:
        """Hold the ball and body still (statically stable); no fall detection meanwhile."""
    def retract_legs(self) -> None:
        """Balance again."""
    def set_locked(self, coordinate: Union[int, str], locked: bool = True) -> None:
        """Lock or free a coordinate (index or joint name), e.g. rigid arms."""
    def is_locked(self, coordinate: Union[int, str]) -> bool: ...
    def schedule_push(self, t: float, frame: str, wrench: _F64, duration: float) -> None:
        """``push`` at time ``t`` (s). Events stay across ``reset`` (rewound)."""
    def schedule_payload(
        self,
        t: float,
        where: _Where,
        mass: float,
        com: Optional[_F64] = None,
        inertia: Optional[_F64] = None,
    ) -> None:
        """``add_payload`` at time ``t`` (s)."""
    def schedule_set_payload_mass(self, t: float, where: _Where, mass: float) -> None: ...
    def schedule_remove_payload(self, t: float, where: _Where) -> None: ...
    def schedule_deploy_legs(self, t: float) -> None: ...
    def schedule_retract_legs(self, t: float) -> None: ...

@final
class ResidualObserver:
    """Residual momentum observer of the 7-DOF ballbot (thesis 4.4.3, eq. 4.12 in the standard
    form of De Luca et al. 2006): ``r = K [p - p(0) - int (tau + C^T v - g + r)]`` with
    ``p = M(q) v`` converges, at cut-off ``gain`` (1/s), to ``J^T F`` of the wrenches the
    environment applies. ``fixed_base=False`` (default): the whole floating-base model, so
    that base motion (measured ``v`` of the ball, lean and yaw) is momentum, not contact;
    ``fixed_base=True``: each arm on a fixed body (base velocity ignored, base rows zero).
    ``gain * dt`` must be below 1 (ValueError otherwise). Each ``step`` also updates both
    hands' wrench estimates ``W = J^T# r - W_0`` (eq. 4.13, a 50-sample moving average)."""

    def __new__(cls, gain: float = 50.0, dt: float = 0.002, fixed_base: bool = False, wrench_damping: float = 1e-3) -> "ResidualObserver": ...
    def step(self, q: _F64, v: _F64, tau: _F64) -> _F64:
        """One sample: ``q``, ``v``, ``tau`` (19 each; ``tau`` the drive's generalised forces on
        the base coordinates and the measured joint torques on the arms). Returns the residual
        (19)."""
    def tare(self) -> None:
        """Take the next wrench estimates as the bias ``W_0``."""
    def wrench(self, arm: str) -> _F64:
        """``[force; moment]`` (6) the environment applies at the ``"left"`` or ``"right"`` hand."""
    def payload_mass(self, arm: str) -> float:
        """Payload in the hand, ``F . g / |g|^2`` (eq. 4.21, kg)."""
    @property
    def residual(self) -> _F64: ...

@final
class TaskSpaceImpedance:
    """Floating-base task-space impedance of one arm on the 19-DOF ballbot (thesis ch. 5):
    ``tau = J^T F* + (I - J^T J^T#) tau_null`` with ``J^T# = Lambda J M^-1`` (eqs. 5.31-5.32),
    the motion (5.19), force (5.25) or compliance (5.30) law for ``F*``, joint regulation in the
    null space (5.33), minimum-jerk pose splines with slerp orientation (5.3.7) re-planned from
    the current reference on every new target. ``gains``: ``"table_5_1"`` or ``"table_5_2"``
    (physical stiffness, critical damping ``b = 2 sqrt(k Lambda_ii)``). Torques saturate to the
    joints' effort limits."""

    def __new__(cls, arm: str = "right", gains: str = "table_5_1", law: str = "motion", dt: float = 0.004) -> "TaskSpaceImpedance": ...
    @property
    def joint_indices(self) -> List[int]:
        """This arm's coordinates in ``q`` (Sim input ``3 + (index - 5)``)."""
    def hand_pose(self, q: _F64) -> "tuple[_F64, _F64]":
        """``(position (3,), quaternion [x, y, z, w] (4,))`` of the hand at ``q``."""
    def start(self, t: float, q: _F64) -> None:
        """Hold the hand pose of ``q`` from ``t``."""
    def set_target(self, t: float, position: _F64, quaternion: _F64, q: _F64, duration: Optional[float] = None) -> None:
        """New pose target; ValueError for a non-unit quaternion, NaN, or a target out of the
        arm's reach from its shoulder (at ``q``); the previous target then stays."""
    def set_force_target(self, wrench: _F64) -> None:
        """Desired wrench (6) of the environment on the hand; ValueError under the motion law."""
    def step(self, t: float, q: _F64, v: _F64, wrench: Optional[_F64] = None) -> _F64:
        """The arm's 7 joint torques at ``t``, ``q``, ``v``; ``wrench`` the estimated hand
        wrench (used by the force and compliance laws). NaN input holds the last command."""
    @property
    def status(self) -> str:
        """``"ok"``, ``"singular"`` (arm Jacobian near singular) or ``"held"``."""
    @property
    def error(self) -> _F64:
        """Pose error ``[p_d - p; e_theta]`` of the last step."""
    def reference_position(self, t: float) -> _F64: ...
@final
class SensorModel:
    """The simulator's sensor models (Table A.1 noise, bias, quantisation, sampling and latency)
    for a plant of the caller's."""
    def __new__(cls, variant: str = "7dof", seed: int = 0, noise: bool = True) -> "SensorModel": ...
    def sample(self, t: float, q: _F64, v: _F64, theta: _F64, arm_torque: _F64) -> Sensors:
        """The readings now, from the true state in the simulator's coordinates."""

@final
class Command:
    """What one ``Controller.step`` commands for the period that starts now."""
    @property
    def tick(self) -> int: ...
    @property
    def mode(self) -> str:
        """The supervisor's mode after the tick."""
    @property
    def fresh(self) -> bool:
        """The sensors were acted on (not lost, not refused as implausible)."""
    @property
    def refused(self) -> Optional[str]:
        """Why the request or target queued for this step was refused, or None."""
    @property
    def events(self) -> List[str]:
        """The supervisor's events of the tick, worded as ``Client.events()`` words them."""
    @property
    def drive(self) -> _F64:
        """Ball drive torques x, y (N m), shape (2,)."""
    @property
    def yaw(self) -> float:
        """Yaw motor torque (N m)."""
    @property
    def arm(self) -> _F64:
        """Arm joint torques (N m), shape (n_arm,), left arm first."""
    @property
    def legs(self) -> str:
        """"keep", "deploy" or "retract"."""
    @property
    def u(self) -> _F64:
        """The torques as ``Sim.step``'s input vector ``[drive x, drive y, yaw, arm...]``."""
    @property
    def payload_kg(self) -> float:
        """The payload the COM-lean weighs (kg; 0 unless ``control.payload_sensing`` weighs one)."""
    @property
    def hand_pose(self) -> tuple[_F64, _F64]:
        """Both hands' poses (left, right) from the measured configuration, (7,) each: x, y, z,
        qx, qy, qz, qw, as ``Client.state()["hand_pose"]``; NaN on the 2-DOF robot."""
    @property
    def task_mode(self) -> tuple[bool, bool]:
        """Which arms (left, right) run the task-space impedance rather than the joint controller."""

@final
class Controller:
    """The controller exactly as ``ballbotd`` runs it, supervisor included, over your plant.
    ``config`` a ballbotd TOML file (default: the embedded deploy/ballbotd.toml), ``variant``
    "7dof" or "2dof", ``overrides`` dotted keys to values; ValueError naming a bad key. Not
    shareable across threads; ``step`` releases the GIL during the tick."""
    def __new__(
        cls,
        config: Optional[Union[str, PathLike[str]]] = None,
        variant: Optional[str] = None,
        overrides: Optional[Dict[str, object]] = None,
    ) -> "Controller": ...
    def step(self, sensors: Optional[object], legs_deployed: Optional[bool] = None) -> Command:
        """One control period on the plant's sensors (a dict or an object such as ``Sensors``
        with ``t``, ``lean``, ``yaw``, ``rate``, ``ball_angle``, ``arm_position``,
        ``arm_position_incremental``, ``arm_torque`` and ``legs_deployed``); None: a lost frame."""
    def send(
        self,
        ball: Optional[tuple[float, float]] = None,
        yaw: float = 0.0,
        request: Optional[str] = None,
    ) -> None:
        """Queue a station target or a request ("balance", "stop", "estop", "reset") for the
        next step; a refusal is that step's ``Command.refused``."""
    def send_ee(
        self,
        hand: str,
        position: tuple[float, float, float],
        quaternion: tuple[float, float, float, float],
        duration: float,
    ) -> None:
        """Queue an end-effector target for the next step."""
    def move_arms(self, q: _F64, duration: float, at: Optional[float] = None) -> None:
        """Queue a minimum-jerk move of every arm joint to ``q`` (rad, (n_arm,) float64, left arm
        first) lasting ``duration`` s from ``at`` (the controller's time, s; default the next
        step), after the moves queued before: the scenarios' arm script (from the arms' zero
        pose). From the first move on every step sets the arm joint references from the plan.
        ValueError for a wrong length, an overlapping move, or one beyond a joint's velocity
        limit or the plan's 20 rad/s^2."""
    @property
    def period(self) -> float: ...
    @property
    def variant(self) -> str: ...
    @property
    def n_arm(self) -> int: ...
    @property
    def mode(self) -> str: ...
    @property
    def mean_tick_ns(self) -> float:
        """Mean wall time of the Rust ticks so far (ns)."""

@final
class Client:
    """A running ``ballbotd`` over iceoryx2 (same machine, same user): ``{prefix}/state``,
    ``{prefix}/command``, ``{prefix}/events``. Raises ``ConnectionError`` when they cannot be
    opened. Not shareable across threads. Every command names the client ``name`` (default
    ``python-<pid>``; 1 to 32 bytes of UTF-8 without control characters, else ValueError).
    Motion commands (targets, balance, stop, reset, end-effector targets) are accepted only
    from the holder of the operator lock (``lock()``); any client may e-stop."""
    def __new__(cls, prefix: str = "ballbot", name: Optional[str] = None) -> "Client": ...
    def state(self) -> Optional[Dict[str, object]]:
        """The newest state (``tick``, ``t``, ``mode``, ``ball``, ``ball_ref``, ``ball_error``,
        ``lean``, ``arm_position``, ``hand_pose`` (left, right: x, y, z, qx, qy, qz, qw),
        ``task_mode`` (left, right), ... as float64 arrays; ``lost``, ``rejected`` and, per
        motor-driver board in config order, ``driver_lost`` and ``driver_rejected`` lists,
        empty on the simulator), or None before the first; a call that finds nothing newer
        returns the last again."""
    def send(
        self,
        ball: Optional[tuple[float, float]] = None,
        yaw: float = 0.0,
        request: Optional[str] = None,
        timeout: float = 2.0,
    ) -> tuple[bool, str]:
        """A station target (``ball``, ``yaw``) or ``request`` ("balance", "stop", "estop",
        "reset"); returns ``(accepted, reason)``. TimeoutError without an answer."""
    def send_ee(
        self,
        hand: str,
        position: tuple[float, float, float],
        quaternion: tuple[float, float, float, float],
        duration: float,
        timeout: float = 2.0,
    ) -> tuple[bool, str]:
        """An end-effector target: ``hand`` "left" or "right", world ``position`` (m),
        ``quaternion`` (x, y, z, w), move ``duration`` (s); returns ``(accepted, reason)``.
        ValueError for an unknown hand, TimeoutError without an answer."""
    def lock(self, timeout: float = 2.0) -> tuple[bool, str]:
        """Take the operator lock (held until ``unlock()`` or this client's end, its process's
        too); ``(accepted, reason)``, refused naming the holder while another client holds it."""
    def unlock(self, timeout: float = 2.0) -> tuple[bool, str]:
        """Give the operator lock back; refused when this client does not hold it."""
    @property
    def name(self) -> str: ...
    def events(self) -> List[Dict[str, object]]:
        """Daemon events since the last call: ``{tick, t, kind, text}``; ``kind`` "fault",
        "mode" or "joint-limit" (supervisor), "clients" (dead clients' resources freed),
        "authority" (the operator lock taken, given back or released, a command refused for
        it, e-stops; naming the client)."""
    @property
    def node_id(self) -> str: ...
class PlanError(ValueError):
    """The planner rejected the task before solving (zero horizon, NaN, negative or
    contradictory weights, an unreachable target, a bad initial state), or the SQP solve did
    not converge."""

def plan(
    task: Union[Dict[str, object], str],
    variant: str = "7dof",
    progress: _Progress = None,
    on_iteration: Optional[Callable[[Dict[str, float]], Any]] = None,
) -> Dict[str, Union[npt.NDArray[np.float64], float, int]]:
    """Solve a whole-body plan (thesis 6.3.1) from a task dict or TOML text (the keys of a
    ``ballbot plan`` task file). ``progress`` is told the SQP iterations done of the most
    allowed; ``on_iteration(dict)`` gets each iteration's ``iteration``, ``cost``,
    ``violation``, ``stationarity``, ``step``. Returns per-knot arrays ``t``, ``q``, ``v``, ``a``, ``h``,
    ``hdot`` (``[l; k]``), ``com``, ``contact_force``, ``ee_left``, ``ee_right`` and the solve's
    ``iterations``, ``solve_s``, ``cost``, ``stationarity``, ``violation``."""
