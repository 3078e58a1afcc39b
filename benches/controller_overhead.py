"""The overhead of ``ballbot.Controller.step`` over the Rust tick it runs, measured side by side in
one run (issue 17: at most 5 us per call). The controller balances the 7-DOF robot closed loop on
``ballbot.Sim``; only the ``step`` calls are timed (``time.perf_counter_ns`` around each), and the
binding times its Rust tick itself (``Controller.mean_tick_ns``, the tick with the GIL released).
The overhead is the difference: reading the sensors out of Python objects, releasing and taking
the GIL, and the ``Command`` object. Run: ``python3 benches/controller_overhead.py [ticks]``."""

import statistics
import sys
import time

import ballbot


def run(ticks, sensors_as):
    ctrl = ballbot.Controller()
    sim = ballbot.Sim("7dof", seed=0)
    sim.deploy_legs()
    ctrl.send(request="balance")
    steps = round(ctrl.period / sim.dt)
    names = ("t", "lean", "yaw", "rate", "ball_angle", "arm_position", "arm_position_incremental", "arm_torque")
    calls = []
    for k in range(ticks):
        s = sim.sensors
        legs = sim.state.legs_deployed
        if sensors_as == "dict":
            s = {n: getattr(s, n) for n in names}
        start = time.perf_counter_ns()
        cmd = ctrl.step(s, legs_deployed=legs)
        calls.append(time.perf_counter_ns() - start)
        if cmd.legs == "retract" and sim.state.legs_deployed:
            sim.retract_legs()
        u = cmd.u
        for _ in range(steps):
            sim.step(u)
        if k % 1000 == 0:
            print(f"  {sensors_as}: tick {k} of {ticks}, mode {cmd.mode}", file=sys.stderr)
    return statistics.fmean(calls) / 1e3, statistics.median(calls) / 1e3, ctrl.mean_tick_ns / 1e3, ctrl.mode


def main():
    ticks = int(sys.argv[1]) if len(sys.argv) > 1 else 5000
    print(f"Controller.step on the 7-DOF robot balancing, {ticks} ticks (us per call)")
    print("| sensors given as | step mean | step median | Rust tick mean | overhead (mean - tick) |")
    print("|---|---|---|---|---|")
    for kind in ("Sensors", "dict"):
        mean, median, tick, mode = run(ticks, kind)
        print(f"| {kind} | {mean:.2f} | {median:.2f} | {tick:.2f} | {mean - tick:.2f} |")
        assert mode == "balancing", mode


if __name__ == "__main__":
    main()
