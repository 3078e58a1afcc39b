"""Tests of the `ballbot` Python package (the PyO3 bindings of crates/model).

Shapes, errors and conventions of `ballbot.Model`, then numerical agreement with Pinocchio:
always against the JSON fixtures in crates/model/tests/fixtures (written from Pinocchio by
scripts/gen_pinocchio_fixtures.py), and, when `pinocchio` is importable, directly against it on
random states. Tolerance (as in crates/model/tests/pinocchio.rs): per array,
``max |ours - pinocchio| <= 1e-9 * max(1, max |pinocchio|)``.

Run from the repository root: ``python3 -m pytest bindings/tests -q`` (scripts/test-python.sh
builds and installs the wheel first).
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import pinocchio_comparison

import ballbot

REPO = Path(__file__).resolve().parents[2]
ROBOTS = REPO / "robots"
FIXTURES = sorted((REPO / "crates" / "model" / "tests" / "fixtures").glob("*.json"))
TOL = 1e-9

BAD_URDF_MISSING_LINK = """<robot name="bad">
  <link name="base"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="ghost"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
</robot>"""

BAD_URDF_JOINT_TYPE = """<robot name="bad">
  <link name="base"/><link name="l1"><inertial><mass value="1"/>
    <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  <joint name="ball_joint" type="spherical"><parent link="base"/><child link="l1"/></joint>
</robot>"""

PENDULUM = """<robot name="pendulum">
  <link name="base"/>
  <link name="arm"><inertial><origin xyz="0 0 -0.5"/><mass value="2"/>
    <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.01"/></inertial></link>
  <joint name="hinge" type="continuous"><parent link="base"/><child link="arm"/>
    <axis xyz="0 1 0"/></joint>
</robot>"""


def assert_close(ours, ref, what=""):
    ours = np.asarray(ours, dtype=float)
    ref = np.asarray(ref, dtype=float)
    assert ours.shape == ref.shape, f"{what}: shape {ours.shape} != {ref.shape}"
    scale = max(1.0, float(np.max(np.abs(ref)))) if ref.size else 1.0
    err = float(np.max(np.abs(ours - ref))) if ref.size else 0.0
    assert err <= TOL * scale, f"{what}: max |err| {err:.3e} > {TOL:g} * {scale:.3e}"


@pytest.fixture(scope="module", params=["7dof", "2dof"])
def ballbot_model(request):
    return ballbot.Model.cmu_ballbot(request.param)


def random_state(m, seed=0):
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(m.lower_limits), m.lower_limits, -math.pi)
    hi = np.where(np.isfinite(m.upper_limits), m.upper_limits, math.pi)
    lo, hi = np.maximum(lo, -3.0), np.minimum(hi, 3.0)
    q = rng.uniform(lo, hi)
    v, a, tau = (rng.standard_normal(m.nv) for _ in range(3))
    return q, v, a, tau


# ------------------------------------------------------------------------------------------
# Loading, properties, shapes
# ------------------------------------------------------------------------------------------
def test_cmu_ballbot_embedded_matches_repo_files():
    for variant in ("7dof", "2dof"):
        path = ROBOTS / f"cmu_ballbot_{variant}.urdf"
        embedded = ballbot.Model.cmu_ballbot(variant)
        from_file = ballbot.Model.from_urdf(path)
        from_str_path = ballbot.Model.from_urdf(str(path))
        text = getattr(ballbot, f"CMU_BALLBOT_{variant.upper()}_URDF")
        assert text == path.read_text(), f"embedded {variant} URDF is stale: rebuild the wheel"
        for other in (from_file, from_str_path, ballbot.Model.from_urdf_string(text)):
            assert other.joint_names == embedded.joint_names
            assert other.frame_names == embedded.frame_names
            assert other.total_mass == embedded.total_mass
    assert ballbot.Model.cmu_ballbot().nv == ballbot.Model.cmu_ballbot("7dof").nv
    with pytest.raises(ValueError, match="3dof"):
        ballbot.Model.cmu_ballbot("3dof")


def test_properties(ballbot_model):
    m = ballbot_model
    assert m.nq == m.nv == len(m.joint_names) == len(m.joint_types)
    assert m.nv == {"cmu_ballbot_7dof": 19, "cmu_ballbot_2dof": 9}[m.name]
    assert m.joint_names[:5] == ["ball_x", "ball_y", "lean_x", "lean_y", "yaw"]
    assert m.joint_types[4] == "continuous"
    assert m.nframes == len(m.frame_names) and "body" in m.frame_names
    assert m.root_link == m.frame_names[0]
    assert m.total_mass > 10
    np.testing.assert_array_equal(m.gravity_vector, [0.0, 0.0, -9.81])
    for lim in (m.lower_limits, m.upper_limits, m.effort_limits, m.velocity_limits):
        assert lim.shape == (m.nv,) and lim.dtype == np.float64
    yaw = m.joint_index("yaw")
    assert m.lower_limits[yaw] == -np.inf and m.upper_limits[yaw] == np.inf
    assert np.all(m.lower_limits <= m.upper_limits)
    for name in m.frame_names:
        assert m.frame_names[m.frame_id(name)] == name
    assert "cmu_ballbot" in repr(m)
    with pytest.raises(KeyError):
        m.joint_index("no_such_joint")


def test_shapes_and_dtypes(ballbot_model):
    m = ballbot_model
    nv = m.nv
    q, v, a, tau = random_state(m)
    frame = m.frame_names[-1]
    expected = {
        "frame_pose": (m.frame_pose(q, frame), (4, 4)),
        "frame_poses": (m.frame_poses(q), (m.nframes, 4, 4)),
        "frame_jacobian": (m.frame_jacobian(q, frame), (6, nv)),
        "frame_bias_acceleration": (m.frame_bias_acceleration(q, v, frame), (6,)),
        "frame_jacobian_time_variation": (m.frame_jacobian_time_variation(q, v, frame), (6, nv)),
        "rnea": (m.rnea(q, v, a), (nv,)),
        "crba": (m.crba(q), (nv, nv)),
        "aba": (m.aba(q, v, tau), (nv,)),
        "gravity": (m.gravity(q), (nv,)),
        "nonlinear_effects": (m.nonlinear_effects(q, v), (nv,)),
        "coriolis_matrix": (m.coriolis_matrix(q, v), (nv, nv)),
        "com": (m.com(q), (3,)),
        "com_velocity": (m.com_velocity(q, v), (3,)),
        "com_jacobian": (m.com_jacobian(q), (3, nv)),
        "centroidal_momentum_matrix": (m.centroidal_momentum_matrix(q), (6, nv)),
        "centroidal_momentum": (m.centroidal_momentum(q, v), (6,)),
        "centroidal_momentum_time_variation": (m.centroidal_momentum_time_variation(q, v), (6,)),
    }
    for name, (x, shape) in expected.items():
        assert isinstance(x, np.ndarray), name
        assert x.shape == shape, f"{name}: {x.shape} != {shape}"
        assert x.dtype == np.float64, name
        assert x.flags.c_contiguous and x.flags.writeable, name
    poses = m.fk(q)
    assert isinstance(poses, dict) and set(poses) == set(m.frame_names)
    assert all(p.shape == (4, 4) for p in poses.values())


def test_results_are_fresh_arrays(ballbot_model):
    m = ballbot_model
    q, v, a, _ = random_state(m)
    r1 = m.rnea(q, v, a)
    keep = r1.copy()
    r1[:] = 0.0  # writing into a result must not touch the model's workspace
    r2 = m.rnea(q, v, a)
    np.testing.assert_array_equal(r2, keep)
    m.rnea(q + 0.1, v, a)
    np.testing.assert_array_equal(r2, keep)


# ------------------------------------------------------------------------------------------
# Conventions and internal consistency
# ------------------------------------------------------------------------------------------
def test_consistency(ballbot_model):
    m = ballbot_model
    q, v, a, tau = random_state(m, seed=3)
    M = m.crba(q)
    np.testing.assert_array_equal(M, M.T)
    assert np.all(np.linalg.eigvalsh(M) > 0)
    nle = m.nonlinear_effects(q, v)
    g = m.gravity(q)
    assert_close(m.rnea(q, v, a), M @ a + nle, "rnea = M a + nle")
    assert_close(m.rnea(q, np.zeros(m.nv), np.zeros(m.nv)), g, "rnea(q, 0, 0) = g")
    assert_close(nle, m.coriolis_matrix(q, v) @ v + g, "nle = C v + g")
    assert_close(m.rnea(q, v, m.aba(q, v, tau)), tau, "rnea(aba(tau)) = tau")
    A = m.centroidal_momentum_matrix(q)
    assert_close(m.centroidal_momentum(q, v), A @ v, "h = A v")
    assert_close(m.com_jacobian(q), A[:3] / m.total_mass, "Jcom = A_lin / mass")
    assert_close(m.com_velocity(q, v), m.com_jacobian(q) @ v, "vcom = Jcom v")
    # at zero acceleration, dh/dt = dA/dt v: central differences of A(q) v along v
    eps = 1e-6
    fd = (m.centroidal_momentum(q + eps * v, v) - m.centroidal_momentum(q - eps * v, v)) / (2 * eps)
    np.testing.assert_allclose(m.centroidal_momentum_time_variation(q, v), fd, atol=1e-5 * max(1.0, np.abs(fd).max()))
    # poses: dict, array and single-frame agree; frame by index == by name
    poses = m.fk(q)
    stack = m.frame_poses(q)
    assert set(poses) == set(m.frame_names)
    for i, name in enumerate(m.frame_names):
        np.testing.assert_array_equal(poses[name], m.frame_pose(q, name))
        np.testing.assert_array_equal(m.frame_pose(q, i), stack[i])
        if m.frame_id(name) == i:
            np.testing.assert_array_equal(poses[name], stack[i])
        T = stack[i]
        assert_close(T[:3, :3] @ T[:3, :3].T, np.eye(3), f"{name}: rotation orthonormal")
        np.testing.assert_array_equal(T[3], [0, 0, 0, 1])
    name = m.frame_names[-1]
    np.testing.assert_array_equal(m.frame_jacobian(q, name), m.frame_jacobian(q, m.frame_id(name)))


def test_frame_jacobian_is_lwa_by_finite_differences(ballbot_model):
    m = ballbot_model
    q, v, _, _ = random_state(m, seed=5)
    name = m.frame_names[-1]
    J = m.frame_jacobian(q, name)
    h = 1e-6
    T1, T0 = m.frame_pose(q + h * v, name), m.frame_pose(q - h * v, name)
    lin = (T1[:3, 3] - T0[:3, 3]) / (2 * h)
    dR = (T1[:3, :3] - T0[:3, :3]) / (2 * h)
    W = dR @ m.frame_pose(q, name)[:3, :3].T  # skew(omega) in world axes
    ang = np.array([W[2, 1], W[0, 2], W[1, 0]])
    np.testing.assert_allclose(J @ v, np.concatenate([lin, ang]), atol=1e-6)
    # dJ/dt v by differences of J v along the motion
    djv = m.frame_bias_acceleration(q, v, name)
    fd = (m.frame_jacobian(q + h * v, name) @ v - m.frame_jacobian(q - h * v, name) @ v) / (2 * h)
    np.testing.assert_allclose(djv, fd, atol=1e-5)
    # dJ/dt in every frame by differences of J along the motion, and dJ/dt v is the bias
    for rf in ("LOCAL", "WORLD", "LOCAL_WORLD_ALIGNED"):
        dJ = m.frame_jacobian_time_variation(q, v, name, rf)
        fd = (m.frame_jacobian(q + h * v, name, rf) - m.frame_jacobian(q - h * v, name, rf)) / (2 * h)
        np.testing.assert_allclose(dJ, fd, atol=1e-5, err_msg=rf)
        np.testing.assert_allclose(m.frame_bias_acceleration(q, v, name, rf), dJ @ v, atol=1e-12, err_msg=rf)


def test_reference_frames_by_name_enum_or_default(ballbot_model):
    m = ballbot_model
    q, v, _, _ = random_state(m, seed=6)
    name = m.frame_names[-1]
    T = m.frame_pose(q, name)
    R, p = T[:3, :3], T[:3, 3]
    lwa = m.frame_jacobian(q, name)
    assert [r.value for r in ballbot.ReferenceFrame] == ["LOCAL", "WORLD", "LOCAL_WORLD_ALIGNED"]
    for rf in ("local_world_aligned", "LOCAL_WORLD_ALIGNED", ballbot.ReferenceFrame.LOCAL_WORLD_ALIGNED, None):
        np.testing.assert_array_equal(m.frame_jacobian(q, name, rf), lwa)
        np.testing.assert_array_equal(m.frame_bias_acceleration(q, v, name, reference=rf), m.frame_bias_acceleration(q, v, name))
    # LOCAL: R^T on both blocks; WORLD: the linear part at the world origin, v_p + p x w.
    local = np.vstack([R.T @ lwa[:3], R.T @ lwa[3:]])
    world = np.vstack([lwa[:3] + np.cross(p, lwa[3:], axis=0), lwa[3:]])
    for rf in ("local", "Local", ballbot.ReferenceFrame.LOCAL):
        np.testing.assert_allclose(m.frame_jacobian(q, name, rf), local, atol=1e-14)
    for rf in ("world", ballbot.ReferenceFrame.WORLD):
        np.testing.assert_allclose(m.frame_jacobian(q, name, reference=rf), world, atol=1e-14)
    with pytest.raises(ballbot.ModelError, match="LOCAL_WORLD_ALIGNED"):
        m.frame_jacobian(q, name, "WORLD_ALIGNED")
    with pytest.raises(ValueError):
        m.frame_jacobian_time_variation(q, v, name, "nope")
    with pytest.raises(TypeError, match="reference"):
        m.frame_bias_acceleration(q, v, name, 3)


def test_continuous_joint_is_one_angle():
    m = ballbot.Model.from_urdf_string(PENDULUM)
    assert m.nq == m.nv == 1 and m.joint_types == ["continuous"]
    # hanging arm, COM 0.5 m below the hinge: g(theta) = m g l sin(theta) about +y
    for theta in (0.3, 0.3 + 2 * math.pi):
        g = m.gravity(np.array([theta]))
        assert_close(g, [2 * 9.81 * 0.5 * math.sin(theta)], "pendulum gravity")
    assert_close(m.crba(np.array([0.0])), [[0.1 + 2 * 0.25]], "pendulum inertia")


def test_link_shadows_joint_of_the_same_name():
    urdf = PENDULUM.replace('joint name="hinge"', 'joint name="arm"').replace('<parent link="base"/>', '<parent link="base"/><origin xyz="0 0 1"/>')
    m = ballbot.Model.from_urdf_string(urdf)
    assert m.frame_names.count("arm") == 2
    link = m.frame_id("arm")
    joint = next(i for i, n in enumerate(m.frame_names) if n == "arm" and i != link)
    q = np.array([0.4])
    poses = m.fk(q)
    np.testing.assert_array_equal(poses["arm"], m.frame_poses(q)[link])
    np.testing.assert_array_equal(m.frame_pose(q, "arm"), m.frame_poses(q)[link])
    np.testing.assert_array_equal(m.frame_pose(q, joint), m.frame_poses(q)[joint])


def test_gravity_vector_setter():
    m = ballbot.Model.cmu_ballbot("2dof")
    q, _, _, _ = random_state(m)
    g0 = m.gravity(q)
    m.gravity_vector = np.array([0.0, 0.0, -2 * 9.81])
    assert_close(m.gravity(q), 2 * g0, "doubled gravity")
    np.testing.assert_array_equal(m.gravity_vector, [0, 0, -19.62])
    with pytest.raises(ValueError, match="gravity_vector"):
        m.gravity_vector = np.zeros(2)
    m.gravity_vector = [0, 0, -9.81]
    np.testing.assert_array_equal(m.gravity_vector, [0, 0, -9.81])
    with pytest.raises(TypeError):
        m.gravity_vector = "down"
    m.gravity_vector = np.zeros(3)
    np.testing.assert_array_equal(m.gravity(q), np.zeros(m.nv))


def test_copy_is_independent():
    m = ballbot.Model.cmu_ballbot("2dof")
    for c in (m.copy(), copy.copy(m), copy.deepcopy(m)):
        c.gravity_vector = np.zeros(3)
        np.testing.assert_array_equal(m.gravity_vector, [0, 0, -9.81])
        assert c.joint_names == m.joint_names


# ------------------------------------------------------------------------------------------
# Inputs: strided, read-only, unaligned, NaN
# ------------------------------------------------------------------------------------------
def test_strided_readonly_and_unaligned_inputs(ballbot_model):
    m = ballbot_model
    q, v, a, _ = random_state(m)
    ref = m.rnea(q, v, a)
    strided = np.empty((m.nv, 3))
    strided[:, 0], strided[:, 1], strided[:, 2] = q, v, a
    assert not strided[:, 0].flags.c_contiguous
    np.testing.assert_array_equal(m.rnea(strided[:, 0], strided[:, 1], strided[:, 2]), ref)
    rev = q[::-1].copy()[::-1]  # negative stride
    assert rev.strides[0] < 0
    np.testing.assert_array_equal(m.rnea(rev, v, a), ref)
    ro = q.copy()
    ro.flags.writeable = False
    np.testing.assert_array_equal(m.rnea(ro, v, a), ref)
    buf = bytearray(8 * m.nv + 1)
    unaligned = np.frombuffer(buf, dtype=np.float64, offset=1, count=m.nv)
    unaligned[:] = q
    assert not unaligned.flags.aligned
    np.testing.assert_array_equal(m.rnea(unaligned, v, a), ref)
    np.testing.assert_array_equal(m.frame_jacobian(strided[:, 0], "body"), m.frame_jacobian(q, "body"))


def test_nan_propagates(ballbot_model):
    m = ballbot_model
    q, v, a, _ = random_state(m)
    q[2] = np.nan
    assert np.isnan(m.rnea(q, v, a)).any()
    assert np.isnan(m.com(q)).any()


# ------------------------------------------------------------------------------------------
# Errors
# ------------------------------------------------------------------------------------------
def test_wrong_length_raises_value_error_naming_the_argument(ballbot_model):
    m = ballbot_model
    q, v, a, tau = random_state(m)
    short = np.zeros(3)
    cases = [
        ("q", lambda: m.crba(short)),
        ("q", lambda: m.fk(short)),
        ("q", lambda: m.frame_poses(short)),
        ("q", lambda: m.frame_pose(short, "body")),
        ("q", lambda: m.frame_jacobian(short, "body")),
        ("v", lambda: m.frame_jacobian_time_variation(q, short, "body")),
        ("v", lambda: m.frame_bias_acceleration(q, short, "body", "LOCAL")),
        ("a", lambda: m.rnea(q, v, short)),
        ("tau", lambda: m.aba(q, v, short)),
        ("v", lambda: m.nonlinear_effects(q, short)),
        ("v", lambda: m.coriolis_matrix(q, short)),
        ("q", lambda: m.gravity(short)),
        ("q", lambda: m.com(short)),
        ("v", lambda: m.com_velocity(q, short)),
        ("q", lambda: m.com_jacobian(short)),
        ("q", lambda: m.centroidal_momentum_matrix(short)),
        ("v", lambda: m.centroidal_momentum(q, short)),
        ("v", lambda: m.centroidal_momentum_time_variation(q, short)),
    ]
    for arg, call in cases:
        with pytest.raises(ballbot.ModelError) as e:
            call()
        assert isinstance(e.value, ValueError)
        msg = str(e.value)
        assert f"`{arg}`" in msg and "length 3" in msg and f"expected {m.nv}" in msg, msg


def test_array_likes_convert_as_numpy_converts_them_and_the_rest_raise_type_error(ballbot_model):
    m = ballbot_model
    q, v, a, _ = random_state(m)
    # Lists, tuples, integer and float32 arrays: what numpy.asarray(x, float64) makes of them.
    for like in (q.astype(np.float32), q.astype(np.int64), list(q), tuple(q), [int(x) for x in q]):
        np.testing.assert_array_equal(m.rnea(like, v, a), m.rnea(np.asarray(like, dtype=np.float64), v, a))
    for bad in (q.reshape(1, -1), 1.0, None, "q", ["a"] * m.nv):
        with pytest.raises(TypeError, match="`q`.*float64"):
            m.rnea(bad, v, a)
    with pytest.raises(TypeError, match="`v`"):
        m.rnea(q, np.stack([v, v]), a)
    with pytest.raises(TypeError, match="frame"):
        m.frame_jacobian(q, 1.5)


def test_unknown_frame_raises_key_error_naming_it(ballbot_model):
    m = ballbot_model
    q, v, _, _ = random_state(m)
    for call in (
        lambda: m.frame_pose(q, "no_such_frame"),
        lambda: m.frame_jacobian(q, "no_such_frame"),
        lambda: m.frame_jacobian_time_variation(q, v, "no_such_frame"),
        lambda: m.frame_bias_acceleration(q, v, "no_such_frame"),
        lambda: m.frame_id("no_such_frame"),
    ):
        with pytest.raises(KeyError) as e:
            call()
        assert isinstance(e.value, ballbot.UnknownFrameError)
        assert isinstance(e.value, ballbot.ModelError)
        assert str(e.value) == "no frame named `no_such_frame`"
    with pytest.raises(ballbot.UnknownFrameError, match="out of range"):
        m.frame_jacobian(q, m.nframes)
    with pytest.raises(ballbot.UnknownFrameError, match="out of range"):
        m.frame_pose(q, -1)
    # the frame-name cache must not leak a previous lookup
    name = m.frame_names[-1]
    m.frame_jacobian(q, name)
    with pytest.raises(KeyError):
        m.frame_jacobian(q, name + "_x")


def test_bad_urdf_raises_model_error_naming_the_element(tmp_path):
    with pytest.raises(ballbot.ModelError, match="`j1`.*`ghost`"):
        ballbot.Model.from_urdf_string(BAD_URDF_MISSING_LINK)
    with pytest.raises(ballbot.ModelError, match="`ball_joint`.*spherical"):
        ballbot.Model.from_urdf_string(BAD_URDF_JOINT_TYPE)
    with pytest.raises(ballbot.ModelError, match="XML"):
        ballbot.Model.from_urdf_string("<robot name='x'><link name='a'></robot>")
    with pytest.raises(ballbot.ModelError, match="robot"):
        ballbot.Model.from_urdf_string("<notarobot/>")
    missing = tmp_path / "missing.urdf"
    with pytest.raises(ballbot.ModelError, match="missing.urdf"):
        ballbot.Model.from_urdf(missing)
    bad = tmp_path / "bad.urdf"
    bad.write_text(BAD_URDF_MISSING_LINK)
    with pytest.raises(ValueError, match="ghost"):
        ballbot.Model.from_urdf(bad)


# ------------------------------------------------------------------------------------------
# Agreement with Pinocchio: JSON fixtures (always)
# ------------------------------------------------------------------------------------------
@pytest.mark.skipif(not FIXTURES, reason="no fixtures in crates/model/tests/fixtures yet")
@pytest.mark.parametrize("path", FIXTURES, ids=[p.stem for p in FIXTURES])
def test_matches_pinocchio_fixture(path):
    fx = json.loads(path.read_text())
    m = ballbot.Model.from_urdf(REPO / fx["urdf"])
    assert m.nv == fx["nv"]
    # perm[k]: our coordinate of Pinocchio's k-th joint
    perm = np.array([m.joint_index(n) for n in fx["joint_names"]])
    types = m.joint_types
    assert [types[i] for i in perm] == fx["joint_types"]
    assert_close(m.total_mass, fx["total_mass"], "total_mass")
    assert_close(m.gravity_vector, fx["gravity"], "gravity_vector")

    def ours(x):  # Pinocchio order -> ours
        y = np.empty(m.nv)
        y[perm] = x
        return y

    ix = np.ix_(perm, perm)
    checked = set()
    for s, smp in enumerate(fx["samples"]):
        q, v, a, tau = (ours(smp[k]) for k in ("q", "v", "a", "tau"))
        w = f"{fx['robot']} sample {s}"
        assert_close(m.rnea(q, v, a)[perm], smp["rnea"], f"{w}: rnea")
        assert_close(m.crba(q)[ix], smp["crba"], f"{w}: crba")
        if smp["aba"] is not None:
            assert_close(m.aba(q, v, tau)[perm], smp["aba"], f"{w}: aba")
        assert_close(m.gravity(q)[perm], smp["gravity"], f"{w}: gravity")
        assert_close(m.nonlinear_effects(q, v)[perm], smp["nle"], f"{w}: nle")
        assert_close(m.coriolis_matrix(q, v)[ix], smp["coriolis"], f"{w}: coriolis")
        assert_close(m.com(q), smp["com"], f"{w}: com")
        assert_close(m.com_velocity(q, v), smp["com_velocity"], f"{w}: com_velocity")
        assert_close(m.com_jacobian(q)[:, perm], smp["com_jacobian"], f"{w}: com_jacobian")
        assert_close(m.centroidal_momentum_matrix(q)[:, perm], smp["ag"], f"{w}: ag")
        assert_close(m.centroidal_momentum(q, v), smp["hg"], f"{w}: hg")
        assert_close(m.centroidal_momentum_time_variation(q, v), smp["dhg"], f"{w}: dhg")
        poses = m.fk(q)
        for name, fr in smp["frames"].items():
            assert_close(poses[name], fr["pose"], f"{w}: pose of {name}")
            if fr.get("jacobian") is not None:
                assert_close(m.frame_jacobian(q, name)[:, perm], fr["jacobian"], f"{w}: J of {name}")
            if fr.get("djv") is not None:
                assert_close(m.frame_bias_acceleration(q, v, name), fr["djv"], f"{w}: dJv of {name}")
            for key, rf in (("local", "LOCAL"), ("world", "WORLD")):
                if fr.get(f"jacobian_{key}") is not None:
                    checked.add(f"jacobian_{key}")
                    assert_close(m.frame_jacobian(q, name, rf)[:, perm], fr[f"jacobian_{key}"], f"{w}: J {rf} of {name}")
            for key, rf in (("lwa", "LOCAL_WORLD_ALIGNED"), ("local", "LOCAL"), ("world", "WORLD")):
                dref = fr.get(f"jacobian_dot_{key}")
                if dref is not None:
                    checked.add(f"jacobian_dot_{key}")
                    dref = np.asarray(dref)
                    assert_close(m.frame_jacobian_time_variation(q, v, name, rf)[:, perm], dref, f"{w}: dJ/dt {rf} of {name}")
                    # Pinocchio's dJ/dt v: the frame's acceleration at zero joint acceleration
                    assert_close(m.frame_bias_acceleration(q, v, name, rf), dref @ smp["v"], f"{w}: dJ/dt v {rf} of {name}")
    # Every fixture carries the three frames' Jacobians and rates (scripts/gen_pinocchio_fixtures.py).
    assert checked == {"jacobian_local", "jacobian_world", "jacobian_dot_lwa", "jacobian_dot_local", "jacobian_dot_world"}


def test_fixtures_exist():
    """The fixture comparison must not silently vanish."""
    assert FIXTURES, "no Pinocchio fixtures: run scripts/gen_pinocchio_fixtures.py"


# ------------------------------------------------------------------------------------------
# Agreement with Pinocchio: directly (when pinocchio is importable)
# ------------------------------------------------------------------------------------------
PIN_URDFS = [
    ROBOTS / "cmu_ballbot_7dof.urdf",
    ROBOTS / "cmu_ballbot_2dof.urdf",
    REPO / "crates/model/tests/data/urdf/panda.urdf",
    REPO / "crates/model/tests/data/urdf/ur5.urdf",
    REPO / "crates/model/tests/data/urdf/double_pendulum_continuous.urdf",
    REPO / "crates/model/tests/data/urdf/random_tree_1.urdf",
    REPO / "crates/model/tests/data/urdf/baxter.urdf",  # joint order differs from Pinocchio's
]


@pytest.mark.parametrize("urdf", PIN_URDFS, ids=[p.stem for p in PIN_URDFS])
def test_matches_pinocchio_directly(urdf):
    """Every algorithm against Pinocchio at random states, through the one comparison
    (scripts/check_example_robot_data.py's `compare`: FK, frame Jacobians, dJ/dt and dJ/dt v in
    the three reference frames, RNEA, CRBA, ABA, gravity, NLE, Coriolis, COM, centroidal)."""
    pin = pytest.importorskip("pinocchio")
    if not urdf.exists():
        pytest.skip(f"{urdf} not in this checkout")
    m = ballbot.Model.from_urdf(urdf, strict=True)
    err, where = pinocchio_comparison().compare(m, pin.buildModelFromUrdf(str(urdf)), urdf.stem)
    assert err <= TOL, f"{urdf.stem}: max relative error {err:.3g} at {where}"
