#!/usr/bin/env python3
"""Load every URDF that example-robot-data ships in Pinocchio and in ballbot, and compare.

Usage (in an environment with the `ballbot` wheel, `pin` and `example-robot-data`, e.g. the test
environment target/venv made by scripts/venv.sh with the `pinocchio` extra):

    python3 scripts/check_example_robot_data.py            # every URDF, a table
    python3 scripts/check_example_robot_data.py tiago go1  # those whose path contains a word

Each URDF gets one outcome:

  agrees             both load (ballbot leniently, the default) and, at random states, FK frame
                     placements, frame Jacobians and dJ/dt v, RNEA, CRBA, ABA, gravity,
                     nonlinear effects, the Coriolis matrix, the COM, its velocity and Jacobian
                     and the centroidal momentum terms agree to 1e-9 (relative: per array,
                     max |ours - pin| <= 1e-9 * max(1, max |pin|), as bindings/tests)
  disagrees          both load, and some quantity differs by more than that (a bug)
  both_refuse        Pinocchio refuses it too (the reasons are printed)
  inconsistent_inertia
                     ballbot refuses a link inertia with a negative principal moment beyond the
                     lenient tolerance (and not welded to the fixed root); Pinocchio loads it, but its own physical-consistency
                     test, the pseudo-inertia of that link's URDF inertial
                     (`pin.Inertia.toPseudoInertia()`, PSD iff the inertia is physical), finds
                     it inconsistent: the defect is one Pinocchio would name
  unsupported        ballbot refuses it for a feature it lacks (the reason is printed)
  pin_refuses        ballbot loads what Pinocchio refuses

Both sides use a fixed root (Pinocchio: `buildModelFromUrdf(path)`, no root joint) and treat mimic
joints as independent joints (Pinocchio's default `mimic=False`; ballbot ignores <mimic>).
bindings/tests/test_example_robot_data.py asserts each URDF's outcome with this module.
"""

from __future__ import annotations

import math
import os
import re
import sys
import warnings
import xml.etree.ElementTree as ET
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

TOL = 1e-9
COND_LIMIT = 1e12
PRISMATIC_UNLIMITED = 10.0  # m, as in scripts/gen_pinocchio_fixtures.py
N_SAMPLES = 4
# At most this many frames get the Jacobian and dJ/dt v comparison (evenly spread), so that the
# 100-joint tiago_dual stays a few seconds; every frame gets its placement compared.
MAX_JACOBIAN_FRAMES = 400


def robots_dir() -> Path:
    """`.../share/example-robot-data/robots` of the installed example-robot-data (the cmeel
    wheel), or $EXAMPLE_ROBOT_DATA_ROBOTS."""
    env = os.environ.get("EXAMPLE_ROBOT_DATA_ROBOTS")
    if env:
        return Path(env)
    from importlib import metadata

    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError as e:
        raise FileNotFoundError("example-robot-data is not installed (pip install example-robot-data)") from e
    d = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    if not d.is_dir():
        raise FileNotFoundError(f"example-robot-data is installed but {d} is missing")
    return d


def example_robot_data_version() -> str:
    from importlib import metadata

    try:
        return metadata.version("example-robot-data")
    except metadata.PackageNotFoundError:
        return "unknown"


def urdfs(root: Path) -> list[str]:
    """Every URDF under `root`, as sorted paths relative to it."""
    return sorted(str(p.relative_to(root)) for p in root.rglob("*.urdf"))


@dataclass
class Result:
    urdf: str
    outcome: str
    reason: str = ""
    max_err: float = float("nan")
    worst: str = ""
    nv: int = 0
    warnings: list[str] = field(default_factory=list)
    # links named by the lenient loader's warnings, in order
    warned_links: list[str] = field(default_factory=list)
    strict_error: str = ""
    pin_error: str = ""


class _Worst:
    def __init__(self):
        self.err, self.what = 0.0, ""

    def __call__(self, ours, ref, what):
        ours = np.asarray(ours, dtype=float)
        ref = np.asarray(ref, dtype=float)
        if ours.shape != ref.shape:
            raise AssertionError(f"{what}: shape {ours.shape} != {ref.shape}")
        if ref.size == 0:
            return
        scale = max(1.0, float(np.max(np.abs(ref))))
        err = float(np.max(np.abs(ours - ref))) / scale
        if not err <= self.err:  # NaN counts as worst
            self.err, self.what = err, what


def _evenly(items, k):
    if len(items) <= k:
        return list(items)
    idx = np.round(np.linspace(0, len(items) - 1, k)).astype(int)
    return [items[i] for i in idx]


def compare(m, pm, name: str, samples: int = N_SAMPLES) -> tuple[float, str]:
    """Largest relative difference between ballbot model `m` and Pinocchio model `pm`, and where."""
    import pinocchio as pin

    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    pd = pm.createData()
    if pm.nv != m.nv:
        return math.inf, f"nv {m.nv} != Pinocchio's {pm.nv}"
    joints = []
    for k, jname in enumerate(m.joint_names):
        jid = pm.getJointId(jname)
        if jid >= pm.njoints:
            return math.inf, f"Pinocchio has no joint {jname}"
        jm = pm.joints[jid]
        cont = jm.nq == 2
        if jm.nv != 1 or cont != (m.joint_types[k] == "continuous"):
            return math.inf, f"joint {jname}: Pinocchio's is {jm.shortname()}, ours {m.joint_types[k]}"
        joints.append((jm.idx_q, jm.idx_v, cont))
    iv = np.array([j[1] for j in joints], dtype=int)
    ixv = np.ix_(iv, iv)
    worst = _Worst()
    worst(m.total_mass, pin.computeTotalMass(pm), "total_mass")

    def to_pin_q(q):
        qp = np.zeros(pm.nq)
        for x, (iq, _, cont) in zip(q, joints):
            if cont:
                qp[iq], qp[iq + 1] = math.cos(x), math.sin(x)
            else:
                qp[iq] = x
        return qp

    def to_pin_v(x):
        y = np.zeros(pm.nv)
        y[iv] = x
        return y

    def sample_q(rng):
        q = np.empty(m.nv)
        for k, (lo, hi, ty) in enumerate(zip(m.lower_limits, m.upper_limits, m.joint_types)):
            unlimited = not (np.isfinite(lo) and np.isfinite(hi) and hi > lo)
            if ty == "prismatic" and max(abs(lo), abs(hi)) > PRISMATIC_UNLIMITED:
                unlimited = True
            if unlimited:
                lo, hi = (-1.0, 1.0) if ty == "prismatic" else (-math.pi, math.pi)
            q[k] = rng.uniform(lo, hi)
        return q

    pin_names = [f.name for f in pm.frames]
    names = [n for n in m.frame_names if pin_names.count(n) == 1]
    if len(names) < m.nv:
        return math.inf, f"only {len(names)} frames known to both for nv {m.nv}"
    jac_names = _evenly(names, MAX_JACOBIAN_FRAMES)
    massive = pin.computeTotalMass(pm) > 0
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    for s in range(samples):
        q = sample_q(rng)
        v, a, tau = (rng.standard_normal(m.nv) for _ in range(3))
        qp, vp, ap, taup = to_pin_q(q), to_pin_v(v), to_pin_v(a), to_pin_v(tau)
        w = f"sample {s}"
        worst(m.rnea(q, v, a), pin.rnea(pm, pd, qp, vp, ap)[iv], f"{w}: rnea")
        M = pin.crba(pm, pd, qp).copy()
        M = np.triu(M) + np.triu(M, 1).T  # Pinocchio fills the upper triangle only
        worst(m.crba(q), M[ixv], f"{w}: crba")
        if m.nv and np.linalg.cond(M) <= COND_LIMIT:
            worst(m.aba(q, v, tau), pin.aba(pm, pd, qp, vp, taup)[iv], f"{w}: aba")
        worst(m.gravity(q), pin.computeGeneralizedGravity(pm, pd, qp)[iv], f"{w}: gravity")
        worst(m.nonlinear_effects(q, v), pin.nonLinearEffects(pm, pd, qp, vp)[iv], f"{w}: nle")
        worst(m.coriolis_matrix(q, v), pin.computeCoriolisMatrix(pm, pd, qp, vp)[ixv], f"{w}: coriolis")
        if massive:  # the COM of a massless robot is 0/0
            pin.centerOfMass(pm, pd, qp, vp)
            worst(m.com(q), pd.com[0], f"{w}: com")
            worst(m.com_velocity(q, v), pd.vcom[0], f"{w}: com_velocity")
            worst(m.com_jacobian(q), pin.jacobianCenterOfMass(pm, pd, qp)[:, iv], f"{w}: com_jacobian")
            Ag = pin.ccrba(pm, pd, qp, vp)
            worst(m.centroidal_momentum_matrix(q), Ag[:, iv], f"{w}: Ag")
            worst(m.centroidal_momentum(q, v), pd.hg.vector, f"{w}: hg")
            dhg = pin.computeCentroidalMomentumTimeVariation(pm, pd, qp, vp, np.zeros(pm.nv)).vector
            worst(m.centroidal_momentum_time_variation(q, v), dhg, f"{w}: dhg")
        pin.forwardKinematics(pm, pd, qp)
        pin.updateFramePlacements(pm, pd)
        poses = m.fk(q)
        for n in names:
            worst(poses[n], pd.oMf[pm.getFrameId(n)].homogeneous, f"{w}: pose of {n}")
        pin.computeJointJacobians(pm, pd, qp)
        pd2 = pm.createData()
        pin.forwardKinematics(pm, pd2, qp, vp, np.zeros(pm.nv))
        for n in jac_names:
            fid = pm.getFrameId(n)
            if m.nv:  # Pinocchio 4.1's getFrameJacobian crashes on a 6 x 0 Jacobian
                worst(m.frame_jacobian(q, n), pin.getFrameJacobian(pm, pd, fid, lwa)[:, iv], f"{w}: J of {n}")
            else:
                assert m.frame_jacobian(q, n).shape == (6, 0)
            acc = pin.getFrameClassicalAcceleration(pm, pd2, fid, lwa).vector
            worst(m.frame_bias_acceleration(q, v, n), acc, f"{w}: dJv of {n}")
        if not m.nv:
            continue
        # The three reference frames, on every eighth frame: J, the 6 x nv dJ/dt and dJ/dt v.
        pin.computeJointJacobiansTimeVariation(pm, pd, qp, vp)
        pin.updateFramePlacements(pm, pd)
        for n in names[:: max(1, len(names) // 8)]:
            fid = pm.getFrameId(n)
            for rf in (pin.ReferenceFrame.LOCAL, pin.ReferenceFrame.WORLD, lwa):
                worst(m.frame_jacobian(q, n, rf), pin.getFrameJacobian(pm, pd, fid, rf)[:, iv], f"{w}: J {rf} of {n}")
                dj = pin.getFrameJacobianTimeVariation(pm, pd, fid, rf)
                worst(m.frame_jacobian_time_variation(q, v, n, rf), dj[:, iv], f"{w}: dJ/dt {rf} of {n}")
                worst(m.frame_bias_acceleration(q, v, n, rf), dj @ vp, f"{w}: dJ/dt v {rf} of {n}")
    return worst.err, worst.what


def _floats(text, n, default=0.0):
    vals = [float(x) for x in (text or "").split()]
    return vals if len(vals) == n else [default] * n


def _rpy(r, p, y):
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def pinocchio_pseudo_inertia_min_eig(path: Path, link: str) -> float:
    """Smallest eigenvalue of Pinocchio's pseudo-inertia of `link`'s URDF inertial (about its
    centre of mass, in the link's axes), normalised by the pseudo-inertia's norm: negative iff
    Pinocchio's own consistency test finds it non-physical (a negative moment or the triangle
    inequality violated; Wensing, Kim and Slotine 2017)."""
    import pinocchio as pin

    for el in ET.parse(path).getroot().findall("link"):
        if el.get("name") != link:
            continue
        inl = el.find("inertial")
        if inl is None:
            break
        mass = float(inl.find("mass").get("value")) if inl.find("mass") is not None else 0.0
        a = inl.find("inertia").attrib if inl.find("inertia") is not None else {}
        g = lambda k: float(a.get(k, 0.0))  # noqa: E731
        inertia = np.array(
            [[g("ixx"), g("ixy"), g("ixz")], [g("ixy"), g("iyy"), g("iyz")], [g("ixz"), g("iyz"), g("izz")]]
        )
        o = inl.find("origin")
        rot = _rpy(*_floats(o.get("rpy") if o is not None else None, 3))
        pseudo = pin.Inertia(mass, np.zeros(3), rot @ inertia @ rot.T).toPseudoInertia().toMatrix()
        return float(np.linalg.eigvalsh(pseudo)[0] / max(np.linalg.norm(pseudo), 1e-300))
    raise KeyError(f"{path}: no link {link} with an inertial")


_INERTIA_LINK = re.compile(r"link `([^`]+)` has an inertia")


def check(root: Path, rel: str, samples: int = N_SAMPLES) -> Result:
    """Load `root/rel` in Pinocchio and in ballbot (lenient and strict) and classify it."""
    import ballbot
    import pinocchio as pin

    path = root / rel
    res = Result(rel, "")
    try:
        pm = pin.buildModelFromUrdf(str(path))
    except Exception as e:  # Pinocchio raises ValueError or RuntimeError
        pm = None
        res.pin_error = " ".join(str(e).split())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            m = ballbot.Model.from_urdf(path)
            ours_error = ""
        except ballbot.ModelError as e:
            m = None
            ours_error = str(e)
    urdf_warnings = [w for w in caught if issubclass(w.category, ballbot.UrdfWarning)]
    res.warnings = [str(w.message) for w in urdf_warnings]
    for w in res.warnings:
        hit = _INERTIA_LINK.search(w)
        if hit and hit.group(1) not in res.warned_links:
            res.warned_links.append(hit.group(1))
    try:
        ballbot.Model.from_urdf(path, strict=True)
    except ballbot.ModelError as e:
        res.strict_error = str(e)
    if m is not None:
        res.nv = m.nv
    if pm is None and m is None:
        res.outcome, res.reason = "both_refuse", f"ours: {ours_error} | Pinocchio: {res.pin_error}"
    elif pm is None:
        res.outcome, res.reason = "pin_refuses", res.pin_error
    elif m is None:
        hit = _INERTIA_LINK.search(ours_error)
        if hit:
            eig = pinocchio_pseudo_inertia_min_eig(path, hit.group(1))
            shared = eig < -1e-12
            res.outcome = "inconsistent_inertia" if shared else "unsupported"
            res.reason = f"{ours_error} | Pinocchio loads it; its pseudo-inertia of `{hit.group(1)}` has min eigenvalue {eig:.3g} (relative)"
        else:
            res.outcome, res.reason = "unsupported", f"{ours_error} | Pinocchio loads it (nv = {pm.nv})"
    else:
        res.max_err, res.worst = compare(m, pm, rel, samples)
        res.outcome = "agrees" if res.max_err <= TOL else "disagrees"
    return res


def main(argv: list[str]) -> int:
    import ballbot
    import pinocchio as pin

    root = robots_dir()
    rels = [r for r in urdfs(root) if not argv[1:] or any(w in r for w in argv[1:])]
    print(f"example-robot-data {example_robot_data_version()} at {root}: {len(rels)} URDFs; pinocchio {pin.__version__}, ballbot {ballbot.__version__}")
    counts: dict[str, int] = {}
    for rel in rels:
        r = check(root, rel)
        counts[r.outcome] = counts.get(r.outcome, 0) + 1
        if r.outcome in ("agrees", "disagrees"):
            detail = f"nv {r.nv:3d}, max rel err {r.max_err:.1e} ({r.worst})"
            if r.warnings:
                detail += f"; {len(r.warnings)} warnings on {', '.join(r.warned_links)}; strict: refused"
        else:
            detail = r.reason
        print(f"{r.outcome:21s} {rel}: {detail}")
    print(", ".join(f"{k}: {v}" for k, v in sorted(counts.items())))
    return 1 if counts.get("disagrees") or counts.get("pin_refuses") else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
