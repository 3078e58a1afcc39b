"""The second terminal next to a running `ballbotd --sim` (README, "The daemon"): read the
robot state over iceoryx2 with `ballbot.Client`, send the right hand an end-effector target
(15 cm forward and 10 cm up in 2 s, the orientation kept), and print the hand approaching it.

    terminal 1:  cargo run --release --bin ballbotd -- --sim --duration 30
    terminal 2:  python3 examples/client_ee_target.py
"""

import time

import ballbot

client = ballbot.Client(name="example-ee-target")  # ballbot/state, ballbot/command, ballbot/events
accepted, reason = client.lock()  # motion commands come only from the operator lock's holder
if not accepted:
    raise SystemExit(f"operator lock: {reason}")
state = client.state()
while state is None or state["mode"] != "balancing":
    time.sleep(0.05)
    state = client.state()
print(f"t {state['t']:.2f} s  mode {state['mode']}  ball {state['ball']}  ball error {state['ball_error'] * 1000:.1f} mm")

hand = state["hand_pose"][1]  # right hand in the world: x, y, z, qx, qy, qz, qw
goal = (hand[0] + 0.15, hand[1], hand[2] + 0.10)
accepted, reason = client.send_ee("right", goal, tuple(hand[3:]), 2.0)
print(f"end-effector target {tuple(round(x, 3) for x in goal)}: {'accepted' if accepted else 'refused: ' + reason}")
if accepted:
    start = client.state()["t"]
    while True:
        state = client.state()
        p = state["hand_pose"][1][:3]
        error = sum((a - b) ** 2 for a, b in zip(p, goal)) ** 0.5
        print(f"t {state['t'] - start:5.2f} s  hand ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f})  {error * 1000:6.1f} mm to go")
        if state["t"] - start > 3.0:
            break
        time.sleep(0.25)
