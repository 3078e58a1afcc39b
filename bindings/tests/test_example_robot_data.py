"""Every URDF of example-robot-data against Pinocchio, live (issue 18, item 3).

Each URDF that example-robot-data ships either loads (leniently, the default) and agrees with
Pinocchio to 1e-9 at random states (FK placements, frame Jacobians, dJ/dt v, RNEA, CRBA, ABA,
gravity, nonlinear effects, Coriolis, COM and centroidal terms), or is refused for the reason
listed in REFUSED below, which is checked too. The lenient loads that warn are listed in WARNED:
each warns about exactly those links and ``strict=True`` refuses it naming the first of them.

Needs the `pinocchio` extra of bindings/pyproject.toml (`pin` and `example-robot-data`, in the
default BALLBOT_TEST_EXTRAS of scripts/venv.sh); skips without it. The comparison itself is in
scripts/check_example_robot_data.py, which prints the whole table.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest
from conftest import pinocchio_comparison

import ballbot

pytest.importorskip("pinocchio")
erd = pinocchio_comparison()

try:
    ROOT = erd.robots_dir()
except FileNotFoundError as e:
    pytest.skip(str(e), allow_module_level=True)
URDFS = erd.urdfs(ROOT)

# Refused, with (outcome, a phrase of our reason, the link or element it names). For
# "inconsistent_inertia" the check also asserts that Pinocchio's own pseudo-inertia test of that
# link's inertial finds it non-physical; for "both_refuse", that Pinocchio refuses it too.
REFUSED = {
    # Moments down to -0.0027 kg m^2 on the hip links: an indefinite spatial inertia, far beyond
    # the 1e-6 tolerated (Pinocchio loads it, and its pseudo-inertia test finds it non-physical).
    "romeo_description/urdf/romeo_laas_small.urdf": ("inconsistent_inertia", "negative principal moment", "LHipPitch_link"),
    # An empty <robot/> left by xacro: no links (Pinocchio: not a valid URDF model).
    "ur_description/urdf/ur3.urdf": ("both_refuse", "no links", ""),
}

_TIAGO = ["base_antenna_left_link", "base_antenna_right_link"]
_ICUB = ["l_ankle_2", "r_hip_2", "r_upper_leg", "r_lower_leg", "r_ankle_1", "r_ankle_2", "head"]
# Lenient loads that warn: the links warned about, in document order. tiago's 1 mg antennas
# (moments -3.5e-8, 3.5e-8, 9.1e-8) and icub's ~1e-20 are within the tolerance; the dummy root
# links (moments 0, 0, 3e-6) of the quadrupeds and anymal_c's cameras and hatch fixed to its
# root are beyond it but welded to the fixed root, where no algorithm reads them; the hands',
# hyq's 1 mg feet, pr2's sensor links and romeo's shoulders violate the triangle inequality
# (from 1.5e-6 to 8e-3 kg m^2), positive definite, so every algorithm is well-posed.
WARNED = {
    "alex_description/urdf/alex_psyonic_hands.urdf": [
        "LeftPsyonicAbilityBaseLink",
        "Left_thumb_base",
        "RightPsyonicAbilityBaseLink",
        "Right_thumb_base",
    ],
    "allegro_hand_description/urdf/allegro_left_hand.urdf": ["link_11.0", "link_7.0", "link_3.0", "link_15.0"],
    "allegro_hand_description/urdf/allegro_right_hand.urdf": ["link_3.0", "link_7.0", "link_11.0", "link_15.0"],
    "hyq_description/robots/hyq_no_sensors.urdf": ["base_link", "lf_foot", "rf_foot", "lh_foot", "rh_foot"],
    "pr2_description/urdf/pr2.urdf": ["sensor_mount_link", "double_stereo_link"],
    "romeo_description/urdf/romeo_small.urdf": ["RShoulderYawLink", "RElbowYawLink"],
    "anymal_b_simple_description/robots/anymal-kinova.urdf": ["base"],
    "anymal_b_simple_description/robots/anymal.urdf": ["base"],
    "anymal_c_simple_description/urdf/anymal.urdf": [
        "depth_camera_front_camera",
        "depth_camera_rear_camera",
        "depth_camera_left_camera",
        "depth_camera_right_camera",
        "hatch",
    ],
    "b1_description/urdf/b1-z1.urdf": ["base"],
    "b1_description/urdf/b1.urdf": ["base"],
    "go1_description/urdf/go1.urdf": ["base"],
    "icub_description/robots/icub.urdf": _ICUB,
    "icub_description/robots/icub_reduced.urdf": _ICUB,
    "tiago_description/robots/tiago.urdf": _TIAGO,
    "tiago_description/robots/tiago_dual.urdf": _TIAGO,
    "tiago_description/robots/tiago_no_hand.urdf": _TIAGO,
}


def test_drones_whose_joints_are_all_fixed_load_with_no_coordinate():
    """hector's quadrotor_base and iris_simple: nv = 0 here as in Pinocchio (both compared above)."""
    for rel in ["hector_description/robots/quadrotor_base.urdf", "iris_description/robots/iris_simple.urdf"]:
        m = ballbot.Model.from_urdf(ROOT / rel, strict=True)
        assert m.nv == 0 and m.crba([]).shape == (0, 0) and m.frame_names, rel


def test_every_urdf_is_found():
    """The table below must not silently shrink: example-robot-data 6.0.0 ships 69 URDFs."""
    assert len(URDFS) >= 69, URDFS
    missing = (set(REFUSED) | set(WARNED)) - set(URDFS)
    assert not missing, f"listed but not shipped: {sorted(missing)}"


@pytest.mark.parametrize("rel", URDFS)
def test_loads_and_agrees_with_pinocchio_or_is_refused_for_the_stated_reason(rel):
    r = erd.check(ROOT, rel)
    if rel in REFUSED:
        outcome, phrase, name = REFUSED[rel]
        assert r.outcome == outcome, f"{rel}: {r.outcome}: {r.reason}"
        assert phrase in r.reason, r.reason
        assert not name or f"`{name}`" in r.reason, r.reason
        if outcome == "both_refuse":
            assert r.pin_error, r.reason
        # Strict refuses whatever lenient refuses.
        assert r.strict_error, rel
        return
    assert r.outcome == "agrees", f"{rel}: {r.outcome} {r.reason} (max rel err {r.max_err:.3g} at {r.worst})"
    assert r.max_err <= erd.TOL
    assert r.warned_links == WARNED.get(rel, []), r.warnings
    if rel in WARNED:
        assert r.strict_error and f"`{WARNED[rel][0]}`" in r.strict_error, r.strict_error
        assert all("loaded as given" in w for w in r.warnings), r.warnings
    else:
        assert not r.strict_error, r.strict_error


def test_lenient_warns_and_strict_refuses_tiagos_antennas():
    """The issue's case, through the Python API: tiago's 1 mg antenna links with a moment of
    -3.5e-8 kg m^2 load with UrdfWarnings (a RuntimeWarning) naming link, defect and size; strict
    raises ModelError naming them; from_urdf_string does the same."""
    path = ROOT / "tiago_description/robots/tiago.urdf"
    with pytest.warns(ballbot.UrdfWarning) as record:
        m = ballbot.Model.from_urdf(path)
    assert issubclass(ballbot.UrdfWarning, RuntimeWarning)
    msgs = [str(w.message) for w in record if w.category is ballbot.UrdfWarning]
    assert any("`base_antenna_left_link`" in s and "negative principal moment" in s and "3.5348" in s for s in msgs), msgs
    assert m.nv == 48
    with pytest.raises(ballbot.ModelError, match="`base_antenna_left_link`.*negative principal moment"):
        ballbot.Model.from_urdf(path, strict=True)
    text = path.read_text()
    with pytest.warns(ballbot.UrdfWarning) as record:
        ballbot.Model.from_urdf_string(text)
    assert [str(w.message) for w in record] == msgs
    with pytest.raises(ballbot.ModelError, match="base_antenna_left_link"):
        ballbot.Model.from_urdf_string(text, strict=True)
    # Warnings as errors: the warning is raised, and no model is returned.
    with warnings.catch_warnings():
        warnings.simplefilter("error", ballbot.UrdfWarning)
        with pytest.raises(ballbot.UrdfWarning):
            ballbot.Model.from_urdf_string(text)
    # A clean URDF warns about nothing.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ballbot.Model.from_urdf(ROOT / "panda_description/urdf/panda.urdf", strict=True)
