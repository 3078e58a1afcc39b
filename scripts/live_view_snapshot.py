#!/usr/bin/env python3
"""A 3D snapshot of a running daemon, taken as Foxglove's 3D panel takes it: over the live
WebSocket (subprotocol foxglove.sdk.v1), from /robot_description (the URDF) and /tf (the frame
tree of the forward kinematics), drawn with matplotlib. For a look at the robot where no
Foxglove or Lichtblick is at hand, and for the docs (docs/foxglove/live-3d.png).

    ballbotd --sim --duration 30 &
    python3 scripts/live_view_snapshot.py --wait 12 --out docs/foxglove/live-3d.png

Needs websockets, foxglove-schemas-protobuf (both in the pyproject `test` extra) and matplotlib.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import struct
import sys
import time
import xml.etree.ElementTree as ET
from datetime import datetime, timezone

import numpy as np

SUBPROTOCOL = "foxglove.sdk.v1"
TOPICS = ["/tf", "/robot_description", "/estimates", "/supervisor", "/sensors"]


def rpy_matrix(r, p, y):
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def transform_matrix(t):
    x, y, z, w = t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w
    m = np.eye(4)
    m[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    m[:3, 3] = [t.translation.x, t.translation.y, t.translation.z]
    return m


def world_poses(tf):
    """Each frame's world pose, composed down the tree from `world`."""
    world = {"world": np.eye(4)}
    pending = list(tf.transforms)
    while pending:
        ready = [x for x in pending if x.parent_frame_id in world]
        if not ready:
            raise ValueError(f"frames without a path to world: {[x.child_frame_id for x in pending]}")
        for x in ready:
            world[x.child_frame_id] = world[x.parent_frame_id] @ transform_matrix(x)
            pending.remove(x)
    return world


def visuals(urdf):
    """(link, 4x4 origin, kind, dims) of every primitive visual of the URDF."""
    out = []
    for link in ET.fromstring(urdf).iter("link"):
        for v in link.iter("visual"):
            o = v.find("origin")
            xyz = [float(a) for a in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
            rpy = [float(a) for a in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
            m = np.eye(4)
            m[:3, :3], m[:3, 3] = rpy_matrix(*rpy), xyz
            g = v.find("geometry")
            for kind in ("sphere", "cylinder", "box"):
                e = g.find(kind) if g is not None else None
                if e is not None:
                    dims = {k: e.get(k) for k in ("radius", "length", "size")}
                    out.append((link.get("name"), m, kind, dims))
    return out


def surface(kind, dims, n=18):
    """Points (3, a, b) of a primitive's surface in its own frame."""
    if kind == "sphere":
        r = float(dims["radius"])
        u, v = np.meshgrid(np.linspace(0, 2 * np.pi, n), np.linspace(0, np.pi, n))
        return np.array([r * np.cos(u) * np.sin(v), r * np.sin(u) * np.sin(v), r * np.cos(v)])
    if kind == "cylinder":
        r, h = float(dims["radius"]), float(dims["length"])
        u, z = np.meshgrid(np.linspace(0, 2 * np.pi, n), np.linspace(-h / 2, h / 2, 2))
        return np.array([r * np.cos(u), r * np.sin(u), z])
    sx, sy, sz = (float(a) / 2 for a in dims["size"].split())
    u, v = np.meshgrid([-1, 1], [-1, 1])
    faces = [np.array([u * sx, v * sy, np.full_like(u, s * sz, dtype=float)]) for s in (-1, 1)]
    return np.concatenate(faces, axis=2)


async def grab(url, wait):
    import websockets
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

    last = {}
    async with websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None) as ws:
        channels = {}
        while not {"/tf", "/robot_description"} <= set(channels):
            m = json.loads(await asyncio.wait_for(ws.recv(), 10))
            if m.get("op") == "advertise":
                channels.update({c["topic"]: c for c in m["channels"]})
        wanted = [t for t in TOPICS if t in channels]
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": i, "channelId": channels[t]["id"]} for i, t in enumerate(wanted)]}))
        end = time.monotonic() + wait
        said = None
        while time.monotonic() < end or "/robot_description" not in last:
            msg = await asyncio.wait_for(ws.recv(), 10)
            if isinstance(msg, bytes) and msg[0] == 1:
                sub, log_time = struct.unpack_from("<IQ", msg, 1)
                last[wanted[sub]] = (log_time, msg[13:])
            left = max(0, int(end - time.monotonic()))
            if left != said:
                said = left
                print(f"live_view_snapshot: {left} s to the snapshot", file=sys.stderr)
    tf_time, tf_bytes = last["/tf"]
    return (
        tf_time,
        FrameTransforms.FromString(tf_bytes),
        json.loads(last["/robot_description"][1])["data"],
        {t: json.loads(b) for t, (_, b) in last.items() if t not in ("/tf", "/robot_description")},
    )


def draw(tf_time, tf, urdf, state, out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    world = world_poses(tf)
    fig = plt.figure(figsize=(12, 6.5))
    when = datetime.fromtimestamp(tf_time / 1e9, tz=timezone.utc).strftime("%Y-%m-%d %H:%M:%S.%f")[:-3]
    mode = state.get("/supervisor", {}).get("mode", "?")
    ball = state.get("/estimates", {}).get("ball", [float("nan")] * 2)
    lean = np.degrees(state.get("/sensors", {}).get("lean", [float("nan")] * 2))
    fig.suptitle(
        f"ballbotd live view over foxglove.sdk.v1: /tf (FK of {len(tf.transforms)} links) and /robot_description\n"
        f"log time {when} UTC, mode {mode}, ball ({ball[0]:+.3f}, {ball[1]:+.3f}) m, lean ({lean[0]:+.2f}, {lean[1]:+.2f}) deg"
    )
    shapes = visuals(urdf)
    for k, (elev, azim) in enumerate([(18, -60), (8, 10)]):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        for link, origin, kind, dims in shapes:
            if link not in world:
                continue
            m = world[link] @ origin
            p = surface(kind, dims)
            pts = np.einsum("ij,jab->iab", m[:3, :3], p) + m[:3, 3][:, None, None]
            color = "tab:orange" if kind == "sphere" else "tab:blue" if link == "body" else "tab:gray"
            ax.plot_surface(pts[0], pts[1], pts[2], color=color, alpha=0.35 if link == "body" else 0.8, linewidth=0)
        for x in tf.transforms:
            a, b = world[x.parent_frame_id][:3, 3], world[x.child_frame_id][:3, 3]
            ax.plot([a[0], b[0]], [a[1], b[1]], [a[2], b[2]], color="black", linewidth=0.8)
        cx, cy = world.get("body", np.eye(4))[:2, 3]
        g = np.linspace(-1.0, 1.0, 5)
        for v in g:
            ax.plot([cx - 1, cx + 1], [cy + v, cy + v], [0, 0], color="lightgray", linewidth=0.6)
            ax.plot([cx + v, cx + v], [cy - 1, cy + 1], [0, 0], color="lightgray", linewidth=0.6)
        ax.set_xlim(cx - 1, cx + 1)
        ax.set_ylim(cy - 1, cy + 1)
        ax.set_zlim(0, 2)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=elev, azim=azim)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"live_view_snapshot: wrote {out}", file=sys.stderr)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--url", default="ws://127.0.0.1:8765")
    ap.add_argument("--wait", type=float, default=5.0, help="seconds to watch before the snapshot")
    ap.add_argument("--out", default="live-3d.png")
    a = ap.parse_args()
    draw(*asyncio.run(grab(a.url, a.wait)), a.out)


if __name__ == "__main__":
    main()
