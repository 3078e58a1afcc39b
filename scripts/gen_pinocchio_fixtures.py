#!/usr/bin/env python3
"""Generate Pinocchio reference fixtures for the `ballbot-model` cross-validation test.

Usage (from anywhere):

    python3 scripts/gen_pinocchio_fixtures.py            # all robots
    python3 scripts/gen_pinocchio_fixtures.py panda ur5  # a subset
    python3 scripts/gen_pinocchio_fixtures.py --keep-urdfs  # on the URDFs already in the repo

``--keep-urdfs`` neither copies the public URDFs nor rewrites the random trees: the models stay
bit for bit as they are (another numpy rounds the random inertias differently in the last digit),
so that adding a quantity leaves every existing fixture value as it was.

Requirements: pinocchio (tested with 4.1.0), numpy, example-robot-data (cmeel wheel).

For every robot it writes ``crates/model/tests/fixtures/<robot>.json``; the public URDFs are copied
to ``crates/model/tests/data/urdf/`` and the procedurally generated random-tree URDFs are written
there too.  Everything is deterministic (fixed seeds; each robot's samples use a seed derived from
its name, so adding a robot does not change the others).

Conventions mirrored from our library (see crates/model/tests/pinocchio.rs):
  * fixed base (no root joint), mimic joints are independent joints (mimic=False);
  * one coordinate per moving joint; a continuous joint's angle theta maps to Pinocchio's
    q = (cos theta, sin theta);
  * spatial vectors / Jacobians are [linear; angular], Jacobians LOCAL_WORLD_ALIGNED ("jacobian",
    "djv"); on the first MAX_REFERENCE_FRAMES Jacobian frames also the Jacobian in LOCAL and WORLD
    ("jacobian_local", "jacobian_world") and Pinocchio's dJ/dt (6 x nv,
    getFrameJacobianTimeVariation) in all three ("jacobian_dot_lwa", "_local", "_world");
  * centroidal momentum h = [l; k] about the COM;
  * Pinocchio excludes bodies welded to the world (root link and its fixed children) from the
    total mass / COM; the fixture's "total_mass" is pin.computeTotalMass(model).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
import xml.etree.ElementTree as ET
import zlib
from pathlib import Path

import numpy as np
import pinocchio as pin

REPO = Path(__file__).resolve().parent.parent
FIXTURE_DIR = REPO / "crates" / "model" / "tests" / "fixtures"
URDF_DIR = REPO / "crates" / "model" / "tests" / "data" / "urdf"

N_SAMPLES = 6
MAX_JACOBIAN_FRAMES = 12
MAX_LEAF_JACOBIAN_FRAMES = 8
COND_LIMIT = 1e12
PRISMATIC_UNLIMITED = 10.0  # m
RANDOM_TREE_SEEDS = {"random_tree_1": 1729, "random_tree_2": 31415}
MAX_REFERENCE_FRAMES = 6  # frames with the LOCAL / WORLD Jacobians and the dJ/dt matrices
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
REFERENCE_FRAMES = {"lwa": LWA, "local": pin.ReferenceFrame.LOCAL, "world": pin.ReferenceFrame.WORLD}


# --------------------------------------------------------------------------------------------
# Locating example-robot-data
# --------------------------------------------------------------------------------------------
def example_robot_data_dir() -> Path:
    """Directory `.../share/example-robot-data/robots` of the installed example-robot-data."""
    try:  # older releases ship a python module
        import example_robot_data  # type: ignore

        p = Path(example_robot_data.getModelPath("panda_description/urdf/panda.urdf"))
        return p / "robots" if (p / "robots").is_dir() else p
    except Exception:
        pass
    candidates = []
    try:
        import cmeel  # type: ignore

        candidates.append(Path(cmeel.__file__).resolve().parent.parent / "cmeel.prefix")
    except Exception:
        pass
    # pinocchio lives inside the cmeel prefix: .../cmeel.prefix/lib/pythonX.Y/site-packages/pinocchio
    pin_dir = Path(pin.__file__).resolve().parent
    candidates.extend(pin_dir.parents)
    for env in ("CMAKE_PREFIX_PATH", "AMENT_PREFIX_PATH", "ROS_PACKAGE_PATH"):
        candidates.extend(Path(p) for p in os.environ.get(env, "").split(os.pathsep) if p)
    for c in candidates:
        d = c / "share" / "example-robot-data" / "robots"
        if d.is_dir():
            return d
    raise SystemExit("example-robot-data not found (pip install example-robot-data)")


def example_robot_data_version(erd: Path) -> str:
    pkg = erd.parent / "package.xml"
    try:
        return ET.parse(pkg).getroot().findtext("version") or "unknown"
    except Exception:
        return "unknown"


# Public robots: name -> path inside example-robot-data/robots
PUBLIC_ROBOTS = {
    "panda": "panda_description/urdf/panda.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "baxter": "baxter_description/urdf/baxter.urdf",
    "talos_reduced": "talos_data/robots/talos_reduced.urdf",
    "double_pendulum_continuous": "double_pendulum_description/urdf/double_pendulum_continuous.urdf",
}
# Our own robots (written by hand in the repo; used in place)
OWN_ROBOTS = {
    "cmu_ballbot_7dof": "robots/cmu_ballbot_7dof.urdf",
    "cmu_ballbot_2dof": "robots/cmu_ballbot_2dof.urdf",
}


# --------------------------------------------------------------------------------------------
# Random tree URDFs
# --------------------------------------------------------------------------------------------
def _f(x: float) -> str:
    return repr(float(x))


def _vec(v) -> str:
    return " ".join(_f(x) for x in v)


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    qv = rng.standard_normal(4)
    qv /= np.linalg.norm(qv)
    w, x, y, z = qv
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _random_inertial(rng: np.random.Generator, indent: str) -> str:
    mass = float(rng.uniform(0.2, 5.0))
    # second moments of a body about principal axes -> principal moments satisfy the triangle
    # inequality strictly
    s = mass * rng.uniform(0.001, 0.05, size=3)
    principal = np.array([s[1] + s[2], s[0] + s[2], s[0] + s[1]])
    rot = _random_rotation(rng)
    inertia = rot @ np.diag(principal) @ rot.T
    xyz = rng.uniform(-0.2, 0.2, size=3)
    rpy = rng.uniform(-math.pi, math.pi, size=3)
    return (
        f"{indent}<inertial>\n"
        f'{indent}  <origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>\n'
        f'{indent}  <mass value="{_f(mass)}"/>\n'
        f'{indent}  <inertia ixx="{_f(inertia[0, 0])}" ixy="{_f(inertia[0, 1])}" ixz="{_f(inertia[0, 2])}" '
        f'iyy="{_f(inertia[1, 1])}" iyz="{_f(inertia[1, 2])}" izz="{_f(inertia[2, 2])}"/>\n'
        f"{indent}</inertial>\n"
    )


def _random_axis(rng: np.random.Generator) -> np.ndarray:
    kind = rng.integers(0, 4)
    if kind == 0:  # aligned, unit
        a = np.zeros(3)
        a[rng.integers(0, 3)] = rng.choice([-1.0, 1.0])
        return a
    if kind == 1:  # aligned, non-unit
        a = np.zeros(3)
        a[rng.integers(0, 3)] = rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 3.0)
        return a
    a = rng.standard_normal(3)  # unaligned, non-unit
    return a / np.linalg.norm(a) * rng.uniform(0.3, 3.0)


def make_random_tree_urdf(name: str, seed: int) -> str:
    """A random kinematic tree exercising all joint types and the awkward URDF corners."""
    rng = np.random.default_rng(seed)
    n_all = int(rng.integers(10, 16))  # number of links, including the base link
    # joint k (k = 1..n_all-1) connects parent[k] -> link k; preferring recent parents gives
    # chains, the randomness gives branches
    parent = {k: int(rng.integers(max(0, k - 4), k)) for k in range(1, n_all)}
    children = {i: [k for k in range(1, n_all) if parent[k] == i] for i in range(n_all)}
    leaves = [k for k in range(1, n_all) if not children[k]]
    inner = [k for k in range(1, n_all) if children[k]]
    types = {}
    types[int(rng.choice(inner))] = "fixed"  # mid-chain fixed joint
    types[int(rng.choice(leaves))] = "fixed"  # fixed joint at a leaf (tool frame)
    rest = [k for k in range(1, n_all) if k not in types]
    pool = ["revolute", "continuous", "prismatic"]
    pool += [str(x) for x in rng.choice(["revolute", "revolute", "continuous", "prismatic", "fixed"], size=len(rest) - 3)]
    rng.shuffle(pool)
    for k, t in zip(rest, pool):
        types[k] = t

    def subtree(i):
        out = [i]
        for c in children[i]:
            out += subtree(c)
        return out

    # massless links: some intermediate links (with children); the fixed leaf alternates
    massless = set()
    for i in range(1, n_all):
        if children[i] and rng.uniform() < 0.35:
            massless.add(i)
    fixed_leaves = [k for k in leaves if types[k] == "fixed"]
    if rng.uniform() < 0.5:
        massless.add(fixed_leaves[0])  # a massless fixed leaf (a tool frame)
    # every moving joint's subtree must carry mass (else the mass matrix is singular)
    for k in range(1, n_all):  # children have larger indices than their parents
        if types[k] != "fixed" and all(i in massless for i in subtree(k)):
            massless.discard(k)

    lines = [f'<?xml version="1.0"?>\n<!-- generated by scripts/gen_pinocchio_fixtures.py, seed {seed} -->\n<robot name="{name}">\n']
    for i in range(n_all):
        lname = "base_link" if i == 0 else f"link_{i}"
        if i in massless:
            if rng.uniform() < 0.5:
                lines.append(f'  <link name="{lname}"/>\n')
            else:
                lines.append(
                    f'  <link name="{lname}">\n    <inertial>\n      <mass value="0"/>\n'
                    f'      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>\n    </inertial>\n  </link>\n'
                )
        else:
            lines.append(f'  <link name="{lname}">\n' + _random_inertial(rng, "    ") + "  </link>\n")
    for c in range(1, n_all):
        p, t = parent[c], types[c]
        pname = "base_link" if p == 0 else f"link_{p}"
        xyz = rng.uniform(-0.5, 0.5, size=3)
        rpy = rng.uniform(-math.pi, math.pi, size=3)
        s = f'  <joint name="joint_{c}" type="{t}">\n    <parent link="{pname}"/>\n    <child link="link_{c}"/>\n'
        s += f'    <origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>\n'
        if t != "fixed":
            s += f'    <axis xyz="{_vec(_random_axis(rng))}"/>\n'
        if t == "revolute":
            s += f'    <limit lower="{_f(-rng.uniform(0.3, 3.0))}" upper="{_f(rng.uniform(0.3, 3.0))}" effort="100" velocity="10"/>\n'
        elif t == "prismatic":
            s += f'    <limit lower="{_f(-rng.uniform(0.05, 1.0))}" upper="{_f(rng.uniform(0.05, 1.0))}" effort="100" velocity="10"/>\n'
        s += "  </joint>\n"
        lines.append(s)
    lines.append("</robot>\n")
    return "".join(lines)


# --------------------------------------------------------------------------------------------
# URDF inspection
# --------------------------------------------------------------------------------------------
class UrdfInfo:
    def __init__(self, path: Path):
        root = ET.parse(path).getroot()
        self.link_names = [l.get("name") for l in root.findall("link")]
        self.joints = {}
        self.joint_names = []
        self.child_links = set()
        self.parent_links = set()
        self.mass_sum = 0.0
        for l in root.findall("link"):
            m = l.find("inertial/mass")
            if m is not None:
                self.mass_sum += float(m.get("value"))
        for j in root.findall("joint"):
            name = j.get("name")
            lim = j.find("limit")
            lower = upper = None
            if lim is not None:
                lower = float(lim.get("lower", 0.0))
                upper = float(lim.get("upper", 0.0))
            self.joints[name] = {"type": j.get("type"), "lower": lower, "upper": upper}
            self.joint_names.append(name)
            self.parent_links.add(j.find("parent").get("link"))
            self.child_links.add(j.find("child").get("link"))
        self.leaf_links = [l for l in self.link_names if l not in self.parent_links]

    def unsupported(self):
        return [n for n, j in self.joints.items() if j["type"] not in ("fixed", "revolute", "continuous", "prismatic")]


# --------------------------------------------------------------------------------------------
# Fixture generation
# --------------------------------------------------------------------------------------------
def mat(a) -> list:
    return [[float(x) for x in row] for row in np.asarray(a)]


def vec(a) -> list:
    return [float(x) for x in np.asarray(a).ravel()]


def evenly(items, k):
    if len(items) <= k:
        return list(items)
    idx = np.round(np.linspace(0, len(items) - 1, k)).astype(int)
    return [items[i] for i in idx]


def generate(robot: str, urdf_path: Path, urdf_rel: str) -> dict:
    info = UrdfInfo(urdf_path)
    bad = info.unsupported()
    if bad:
        raise ValueError(f"unsupported joint types {[(n, info.joints[n]['type']) for n in bad]}")
    model = pin.buildModelFromUrdf(str(urdf_path), mimic=False)
    data = model.createData()
    assert np.allclose(model.gravity.linear, [0, 0, -9.81]) and np.allclose(model.gravity.angular, 0)

    joint_names, joint_types, ranges, cont = [], [], [], []
    for jid in range(1, model.njoints):
        jm = model.joints[jid]
        name = model.names[jid]
        if jm.nv == 0:
            continue
        assert jm.nv == 1, f"{name}: nv={jm.nv}"
        assert jm.idx_v == len(joint_names), "joint order != velocity order"
        ut = info.joints[name]["type"]
        short = jm.shortname()
        is_cont = "RevoluteUnbounded" in short or "RUB" in short
        assert (ut == "continuous") == is_cont, (name, ut, short)
        assert (ut == "prismatic") == ("Prismatic" in short or short.startswith("JointModelP")), (name, ut, short)
        lo, hi = info.joints[name]["lower"], info.joints[name]["upper"]
        # "unlimited": continuous, no/empty limit range, or (prismatic) a placeholder range
        # beyond +-PRISMATIC_UNLIMITED m, e.g. a ballbot's ball_x in [-1000, 1000]: sampling
        # hundreds of metres from the origin only measures Pinocchio's own round-off (its
        # Coriolis matrix loses ~1e-9 relative there; the dynamics are translation invariant)
        unlimited = ut == "continuous" or lo is None or not (hi > lo) or not math.isfinite(hi - lo)
        if ut == "prismatic" and not unlimited and max(abs(lo), abs(hi)) > PRISMATIC_UNLIMITED:
            unlimited = True
        if unlimited:
            rng_ = (-1.0, 1.0) if ut == "prismatic" else (-math.pi, math.pi)
        else:
            rng_ = (lo, hi)
        joint_names.append(name)
        joint_types.append(ut)
        ranges.append(rng_)
        cont.append(is_cont)
    nv = model.nv
    assert nv == len(joint_names)

    def to_pin_q(q):
        qp = np.zeros(model.nq)
        for k, jid in enumerate(j for j in range(1, model.njoints) if model.joints[j].nv > 0):
            iq = model.joints[jid].idx_q
            if cont[k]:
                qp[iq], qp[iq + 1] = math.cos(q[k]), math.sin(q[k])
            else:
                qp[iq] = q[k]
        return qp

    # frames: unique names that are URDF links or joints
    from collections import Counter

    counts = Counter(f.name for f in model.frames)
    urdf_names = set(info.link_names) | set(info.joint_names)
    frame_names = [
        f.name
        for f in model.frames
        if counts[f.name] == 1 and f.name in urdf_names and f.name not in ("universe", "root_joint")
    ]
    missing = sorted(urdf_names - set(frame_names))
    if missing:
        print(f"  note: URDF names without a unique Pinocchio frame (skipped): {missing}")
    leaves = [n for n in frame_names if n in info.leaf_links]
    jac_frames = evenly(leaves, MAX_LEAF_JACOBIAN_FRAMES)
    joint_frames = [n for n in frame_names if n in info.joints and n not in jac_frames]
    jac_frames += evenly(joint_frames, MAX_JACOBIAN_FRAMES - len(jac_frames))
    if len(jac_frames) < MAX_JACOBIAN_FRAMES:
        rest = [n for n in frame_names if n not in jac_frames]
        jac_frames += evenly(rest, MAX_JACOBIAN_FRAMES - len(jac_frames))
    jac_set = set(jac_frames)
    ref_frames = evenly(jac_frames, MAX_REFERENCE_FRAMES)

    rng = np.random.default_rng(zlib.crc32(robot.encode()))
    samples = []
    for s in range(N_SAMPLES):
        print(f"  {robot}: sample {s + 1}/{N_SAMPLES}", flush=True)
        q = np.array([rng.uniform(lo, hi) for lo, hi in ranges])
        v = rng.standard_normal(nv)
        a = rng.standard_normal(nv)
        tau = rng.standard_normal(nv)
        qp = to_pin_q(q)
        zero = np.zeros(nv)

        rnea = pin.rnea(model, data, qp, v, a).copy()
        M = pin.crba(model, data, qp).copy()
        M = np.triu(M) + np.triu(M, 1).T
        cond = np.linalg.cond(M)
        aba = None
        if cond <= COND_LIMIT:
            aba = pin.aba(model, data, qp, v, tau).copy()
        grav = pin.computeGeneralizedGravity(model, data, qp).copy()
        nle = pin.nonLinearEffects(model, data, qp, v).copy()
        C = pin.computeCoriolisMatrix(model, data, qp, v).copy()

        pin.centerOfMass(model, data, qp, v)
        com = data.com[0].copy()
        vcom = data.vcom[0].copy()
        Jcom = pin.jacobianCenterOfMass(model, data, qp).copy()
        Ag = pin.ccrba(model, data, qp, v).copy()
        hg = data.hg.vector.copy()
        dhg = pin.computeCentroidalMomentumTimeVariation(model, data, qp, v, zero).vector.copy()

        # sanity checks of the reference itself
        scale = lambda x: max(1.0, float(np.max(np.abs(x))))
        assert np.max(np.abs(rnea - (M @ a + nle))) <= 1e-9 * scale(rnea)
        assert np.max(np.abs(nle - (C @ v + grav))) <= 1e-9 * scale(nle)
        assert np.max(np.abs(hg - Ag @ v)) <= 1e-9 * scale(hg)
        assert np.max(np.abs(vcom - Jcom @ v)) <= 1e-9 * scale(vcom)
        if aba is not None:
            assert np.max(np.abs(M @ aba + nle - tau)) <= 1e-7 * scale(tau), "aba inconsistent"
        pin.computeCentroidalMapTimeVariation(model, data, qp, v)
        assert np.max(np.abs(data.dAg @ v - dhg)) <= 1e-9 * scale(dhg)

        pin.computeJointJacobians(model, data, qp)
        pin.updateFramePlacements(model, data)
        frames = {}
        for name in frame_names:
            fid = model.getFrameId(name)
            entry = {"pose": mat(data.oMf[fid].homogeneous)}
            if name in jac_set:
                entry["jacobian"] = mat(pin.getFrameJacobian(model, data, fid, LWA))
            if name in ref_frames:
                for key in ("local", "world"):
                    entry[f"jacobian_{key}"] = mat(pin.getFrameJacobian(model, data, fid, REFERENCE_FRAMES[key]))
            frames[name] = entry
        pin.computeJointJacobiansTimeVariation(model, data, qp, v)
        pin.updateFramePlacements(model, data)
        data2 = model.createData()
        pin.forwardKinematics(model, data2, qp, v, zero)
        for name in jac_frames:
            fid = model.getFrameId(name)
            dJ = pin.getFrameJacobianTimeVariation(model, data, fid, LWA)
            djv = dJ @ v
            # d/dt (J v) at a = 0 is the classical acceleration of the frame origin
            acc = pin.getFrameClassicalAcceleration(model, data2, fid, LWA).vector
            assert np.max(np.abs(djv - acc)) <= 1e-9 * scale(acc), (name, djv, acc)
            frames[name]["djv"] = vec(djv)
            if name in ref_frames:
                for key, rf in REFERENCE_FRAMES.items():
                    frames[name][f"jacobian_dot_{key}"] = mat(pin.getFrameJacobianTimeVariation(model, data, fid, rf))

        samples.append(
            {
                "q": vec(q),
                "v": vec(v),
                "a": vec(a),
                "tau": vec(tau),
                "rnea": vec(rnea),
                "crba": mat(M),
                "aba": None if aba is None else vec(aba),
                "gravity": vec(grav),
                "nle": vec(nle),
                "coriolis": mat(C),
                "com": vec(com),
                "com_velocity": vec(vcom),
                "com_jacobian": mat(Jcom),
                "ag": mat(Ag),
                "hg": vec(hg),
                "dhg": vec(dhg),
                "frames": frames,
            }
        )
        if aba is None:
            print(f"    mass matrix cond {cond:.3g} > {COND_LIMIT:g}: aba skipped")

    return {
        "robot": robot,
        "urdf": urdf_rel,
        "pinocchio_version": pin.__version__,
        "gravity": vec(model.gravity.linear),
        "joint_names": joint_names,
        "joint_types": joint_types,
        "nv": nv,
        "total_mass": float(pin.computeTotalMass(model)),
        # informational: Pinocchio's total_mass excludes bodies welded to the fixed base
        "urdf_link_mass_sum": info.mass_sum,
        "frame_names_checked": frame_names,
        "jacobian_frames_checked": jac_frames,
        "reference_frames_checked": ref_frames,
        "samples": samples,
    }


def write_fixture(robot: str, fixture: dict):
    FIXTURE_DIR.mkdir(parents=True, exist_ok=True)
    out = FIXTURE_DIR / f"{robot}.json"
    with open(out, "w") as f:
        json.dump(fixture, f)
        f.write("\n")
    size = out.stat().st_size
    print(f"  wrote {out.relative_to(REPO)} ({size / 1e6:.2f} MB, nv={fixture['nv']}, "
          f"{len(fixture['frame_names_checked'])} frames, {len(fixture['jacobian_frames_checked'])} with Jacobians)")
    if size > 3.5e6:
        print(f"  WARNING: {out.name} is larger than ~3 MB")


def main(argv):
    keep_urdfs = "--keep-urdfs" in argv[1:]
    wanted = set(a for a in argv[1:] if a != "--keep-urdfs")
    erd = example_robot_data_dir()
    erd_version = example_robot_data_version(erd)
    print(f"pinocchio {pin.__version__}, example-robot-data {erd_version} at {erd}")
    URDF_DIR.mkdir(parents=True, exist_ok=True)

    jobs = []  # (robot, absolute urdf, relative urdf)
    for robot, rel in PUBLIC_ROBOTS.items():
        dst = URDF_DIR / f"{robot}.urdf"
        if (not wanted or robot in wanted) and not keep_urdfs:
            shutil.copyfile(erd / rel, dst)
        jobs.append((robot, dst))
    for robot, seed in RANDOM_TREE_SEEDS.items():
        dst = URDF_DIR / f"{robot}.urdf"
        if (not wanted or robot in wanted) and not keep_urdfs:
            dst.write_text(make_random_tree_urdf(robot, seed))
        jobs.append((robot, dst))
    for robot, rel in OWN_ROBOTS.items():
        jobs.append((robot, REPO / rel))

    skipped = []
    for robot, path in jobs:
        if wanted and robot not in wanted:
            continue
        if not path.exists():
            print(f"{robot}: {path.relative_to(REPO)} does not exist yet, skipped")
            skipped.append(robot)
            continue
        print(f"{robot}: {path.relative_to(REPO)}")
        try:
            fixture = generate(robot, path, str(path.relative_to(REPO)))
        except ValueError as e:
            print(f"{robot}: skipped ({e})")
            skipped.append(robot)
            continue
        write_fixture(robot, fixture)
    if skipped:
        print(f"skipped: {skipped}")


if __name__ == "__main__":
    main(sys.argv)
