"""Drive `ballbot.Sim` with `ballbot.TaskSpaceImpedance` on both arms and weigh a payload with
`ballbot.ResidualObserver` (thesis 4.4.3, ch. 5): on legs, the right hand moves 10 cm up and
back with a minimum-jerk spline, a 2 kg mass is put in it, and the observer weighs it.

Run after installing the wheel (scripts/test-python.sh builds and installs it):
    python3 examples/taskspace_with_observer.py
"""

import numpy as np

import ballbot

q = np.zeros(19)
for a, sign in ((5, 1.0), (12, -1.0)):  # both elbows bent, hands in front
    q[a], q[a + 1], q[a + 3] = 0.4, 0.25 * sign, 1.4

sim = ballbot.Sim("7dof", seed=0)  # sensor noise, friction, actuator lag on
sim.reset(q)
sim.deploy_legs()  # statically stable (4.6.1): the base does not move

arms = [ballbot.TaskSpaceImpedance(side, gains="table_5_2") for side in ("left", "right")]
for arm in arms:
    arm.start(0.0, q)
observer = ballbot.ResidualObserver(gain=50.0, dt=0.004)
p0, quat0 = arms[1].hand_pose(q)
arms[1].set_target(0.5, p0 + np.array([-0.05, 0.0, 0.1]), quat0, q, duration=2.0)

dt, t = 0.004, 0.0  # the arm loop at 250 Hz, four 1 ms simulator steps a tick
q_meas = q.copy()
v_est = np.zeros(19)
while t < 9.0:
    s = sim.sensors
    # Measured configuration and a differenced, filtered joint velocity (base at rest on legs).
    q_new = q_meas.copy()
    q_new[5:] = s.arm_position
    v_est[5:] += 0.3 * ((q_new[5:] - q_meas[5:]) / dt - v_est[5:])
    q_meas = q_new
    tau = np.zeros(19)
    tau[5:] = s.arm_torque
    observer.step(q_meas, v_est, tau)
    if abs(t - 3.0) < dt / 2:
        observer.tare()  # W_0 with the empty hand (eq. 4.13)
    if abs(t - 4.0) < dt / 2:
        p_before, _ = arms[1].hand_pose(sim.state.q)
        sim.add_payload("right", 2.0)
    u = np.zeros(sim.nu)
    for arm in arms:
        u[[i - 2 for i in arm.joint_indices]] = arm.step(t, q_meas, v_est)
    for _ in range(4):
        sim.step(u)
    t += dt

goal = p0 + np.array([-0.05, 0.0, 0.1])
p, _ = arms[1].hand_pose(sim.state.q)
print(f"hand {np.linalg.norm(p_before - goal) * 1000:.1f} mm from its target before the load, "
      f"{np.linalg.norm(p - goal) * 1000:.1f} mm with 2 kg (800 N/m of Table 5.2), status {arms[1].status}")
# Joint friction (stick-slip) biases the weighing by a few tenths of a kilogram here; see
# tests/taskspace_scenarios.rs (wrench-estimate) for the measured errors.
print(f"payload estimate {observer.payload_mass('right'):.2f} kg (2.00 kg in the hand)")
