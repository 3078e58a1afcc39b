"""ballbot: the CMU ballbot robot model, simulator and controller tools, in Rust, with numpy
in and out.

Quick start::

    import numpy as np
    import ballbot

    m = ballbot.Model.cmu_ballbot("7dof")        # or ballbot.Model.from_urdf(path)
    q = np.zeros(m.nq)
    M = m.crba(q)                                # (nv, nv) mass matrix
    J = m.frame_jacobian(q, "ee_left")           # (6, nv), LOCAL_WORLD_ALIGNED, [linear; angular]
    Jl = m.frame_jacobian(q, "ee_left", "LOCAL")  # or "WORLD", or ballbot.ReferenceFrame.LOCAL

    sim = ballbot.Sim("7dof", seed=0)            # dt 1 ms, sensor noise on
    q0 = np.zeros(sim.nq); q0[2] = 0.05          # lean x 0.05 rad
    sim.reset(q0)
    while not sim.state.fell:                    # open loop: it falls (ballbot.FallenError after)
        s = sim.step()                           # u = zeros(sim.nu), in sim.input_names order
    print(s.fall_time, sim.sensors.lean)

Bring your own plant: ``ballbot.Controller`` is the controller exactly as ``ballbotd`` runs it
(supervisor included); each ``step(sensors)`` returns the command for the next period::

    ctrl = ballbot.Controller()                  # the daemon's default config, or config=path
    ctrl.send(request="balance")
    cmd = ctrl.step(my_plant_sensors)            # a dict or object of SensorFrame fields
    my_plant.apply(cmd.drive, cmd.yaw, cmd.arm, cmd.legs)

Conventions (follow Pinocchio where it has one): SI units; one coordinate per moving joint
(``nq == nv``, a continuous joint is one angle, not Pinocchio's cos/sin pair); spatial vectors
and Jacobians ``[linear; angular]``; frame Jacobians LOCAL_WORLD_ALIGNED unless ``reference``
says LOCAL or WORLD (:class:`ReferenceFrame`); centroidal momentum
``[l; k]`` about the centre of mass. Inputs are array-likes, converted as
``numpy.asarray(x, dtype=float64)`` converts them (a float64 array is read in place); NaN inputs
propagate to the outputs unchecked.
"""

from ._native import (
    CMU_BALLBOT_2DOF_URDF,
    Client,
    CMU_BALLBOT_7DOF_URDF,
    Command,
    Controller,
    FallenError,
    Model,
    ModelError,
    ScenarioError,
    ResidualObserver,
    PlanError,
    Sensors,
    SensorModel,
    Sim,
    SimError,
    SimState,
    SimUnknownFrameError,
    TaskSpaceImpedance,
    UnknownFrameError,
    UrdfWarning,
    __version__,
    plan,
)
from ._reference import ReferenceFrame
from . import scenario
from .scenario import sweep

__all__ = [
    "CMU_BALLBOT_2DOF_URDF",
    "Client",
    "CMU_BALLBOT_7DOF_URDF",
    "Command",
    "Controller",
    "FallenError",
    "Model",
    "ModelError",
    "ScenarioError",
    "ResidualObserver",
    "PlanError",
    "ReferenceFrame",
    "Sensors",
    "SensorModel",
    "Sim",
    "SimError",
    "SimState",
    "SimUnknownFrameError",
    "TaskSpaceImpedance",
    "UnknownFrameError",
    "UrdfWarning",
    "__version__",
    "scenario",
    "sweep",
    "plan",
]
