"""Tests of `ballbot.scenario`, the Python binding of the scenario runner (src/scenario, the
same code as `ballbot scenario run`).

The thesis figures themselves are asserted for every scenario in tests/scenarios.rs; here one
scenario's metrics are checked against its figure to show the binding runs the same runner, and
the overrides, errors, series and outputs are checked.
"""

from __future__ import annotations

import numpy as np
import pytest

import ballbot
import ballbot.scenario as scenario

SCENARIOS = [
    "lift-10kg-2dof",
    "max-payload-2dof",
    "transport-handover-2dof",
    "lift-yaw-place-2dof",
    "push-recovery-2dof",
    "single-arm-extension",
    "double-arm-flexion",
    "choreography",
    "lift-increasing-payload",
    "wrench-estimate",
    "dumbbell-lift",
    "box-pick-legs",
    "ee-min-jerk",
    "posture-under-push",
    "wine-glass",
    "cup-circle",
    "box-pick",
]
STANDARD = ["fell", "duration_s", "ball_error_max_m", "ball_error_steady_m", "lean_max_deg", "lean_final_deg"]


def test_list_names_every_scenario_in_catalogue_order():
    names = scenario.list()
    assert names[: len(SCENARIOS)] == SCENARIOS
    assert {"wrench-estimate", "ee-min-jerk", "box-pick", "wb-single-ee", "wb-far-ee"} <= set(names)
    assert len(set(names)) == len(names)
    assert ballbot.scenario is scenario


def test_describe_gives_the_thesis_figure_and_the_parameters():
    d = scenario.describe("lift-10kg-2dof")
    assert d["thesis"].startswith("3.3.1")
    assert "0.045" in d["target"]
    p = d["params"]
    assert p["payload_kg"]["default"] == 10.0 and p["payload_kg"]["unit"] == "kg"
    assert p["com_compensation"]["default"] is True
    assert p["seed"]["default"] == 0


@pytest.fixture(scope="module")
def lift():
    return scenario.run("lift-10kg-2dof")


def test_lift_10kg_meets_the_thesis_figures(lift):
    m = lift["metrics"]
    for key in STANDARD + ["mass_estimate_kg", "mass_true_kg"]:
        assert key in m, key
    assert m["fell"] is False
    assert m["duration_s"] == pytest.approx(10.0, abs=0.01)
    # 3.3.1: <= 0.045 m while lifting, <= 0.02 m steady; the payload weighed within 0.5 kg.
    assert m["ball_error_max_m"] <= 0.045
    assert m["ball_error_steady_m"] <= 0.02
    assert abs(m["mass_estimate_kg"] - 10.0) <= 0.5
    assert m["mass_true_kg"] == 10.0


def test_series_are_float_arrays_one_sample_per_tick(lift):
    s = lift["series"]
    t = s["t"]
    assert isinstance(t, np.ndarray) and t.dtype == np.float64
    assert len(t) == 5000
    assert np.allclose(np.diff(t), 0.002)
    for name in ["ball_x", "ball_y", "ball_err_x", "lean_x", "lean_cmd_x", "tilt", "payload_kg", "payload_est_kg"]:
        assert s[name].shape == t.shape, name
    # The metrics are those of the series.
    err = np.hypot(s["ball_err_x"], s["ball_err_y"])
    assert err.max() == pytest.approx(lift["metrics"]["ball_error_max_m"], rel=1e-12)
    # The arm joints and their references are recorded; the lift reaches 80 deg.
    arm = [k for k in s if k.startswith("q_") and not k.endswith("_ref")]
    assert len(arm) == 4
    assert max(np.degrees(s[k][-1]) for k in arm) == pytest.approx(80.0, abs=2.0)
    assert lift["params"]["payload_kg"] == "10"


def test_overrides_and_the_ablation_change_the_run(lift):
    off = scenario.run("lift-10kg-2dof", com_compensation=False)
    # Thesis: 86% less ball error with COM-lean.
    assert lift["metrics"]["ball_error_max_m"] <= 0.14 * off["metrics"]["ball_error_max_m"]
    light = scenario.run("lift-10kg-2dof", payload_kg=5, duration_s=6.0)
    assert light["metrics"]["duration_s"] == pytest.approx(6.0, abs=0.01)
    assert light["params"]["payload_kg"] == "5"
    assert abs(light["metrics"]["mass_estimate_kg"] - 5.0) <= 0.5


def test_same_seed_same_result_other_seed_differs():
    a = scenario.run("double-arm-flexion", duration_s=3.0, seed=1)
    b = scenario.run("double-arm-flexion", duration_s=3.0, seed=1)
    c = scenario.run("double-arm-flexion", duration_s=3.0, seed=2)
    assert a["metrics"] == b["metrics"]
    assert np.array_equal(a["series"]["ball_x"], b["series"]["ball_x"])
    assert not np.array_equal(a["series"]["ball_x"], c["series"]["ball_x"])


def test_an_unknown_override_names_the_key_and_lists_the_valid_ones():
    with pytest.raises(ballbot.ScenarioError) as e:
        scenario.run("lift-10kg-2dof", payload_mass=12.0)
    msg = str(e.value)
    assert "payload_mass" in msg
    for key in scenario.describe("lift-10kg-2dof")["params"]:
        assert key in msg, key
    assert isinstance(e.value, ValueError)


def test_a_bad_value_names_the_key():
    with pytest.raises(ballbot.ScenarioError, match=r"payload_kg.*outside its range"):
        scenario.run("lift-10kg-2dof", payload_kg=-1.0)
    with pytest.raises(ballbot.ScenarioError, match=r"payload_kg.*must be a number"):
        scenario.run("lift-10kg-2dof", payload_kg="heavy")
    with pytest.raises(ballbot.ScenarioError, match=r"com_compensation.*true or false"):
        scenario.run("lift-10kg-2dof", com_compensation=2.5)
    with pytest.raises(ballbot.ScenarioError, match=r"payload_kg.*outside its range"):
        scenario.run("lift-10kg-2dof", payload_kg=float("nan"))
    with pytest.raises(TypeError, match="payload_kg"):
        scenario.run("lift-10kg-2dof", payload_kg=[1.0])


def test_an_unknown_scenario_lists_the_scenarios():
    for call in (lambda: scenario.run("no-such-scenario"), lambda: scenario.describe("no-such-scenario")):
        with pytest.raises(ballbot.ScenarioError) as e:
            call()
        assert "no-such-scenario" in str(e.value)
        assert all(name in str(e.value) for name in SCENARIOS)


def test_a_fall_is_a_result_not_an_error():
    # A lean loop detuned to 1 rad/s, without COM-lean, cannot hold 20 kg lifted to 120 deg.
    r = scenario.run("lift-10kg-2dof", payload_kg=20.0, lift_deg=120.0, com_compensation=False, inner_omega=1.0)
    assert r["metrics"]["fell"] is True
    assert r["metrics"]["duration_s"] < 10.0


def test_mcap_log_and_png_are_written(tmp_path):
    mcap, png = tmp_path / "run.mcap", tmp_path / "run.png"
    r = scenario.run("single-arm-extension", duration_s=2.0, mcap=mcap, plot=str(png))
    assert len(r["series"]["t"]) == 1000
    assert mcap.read_bytes()[:8] == b"\x89MCAP0\r\n"
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_a_sweep_runs_the_grid_times_the_seeds_resumes_and_matches_single_runs(tmp_path):
    out = tmp_path / "sweep.csv"
    grid = {"plant_body_mass_scale": [0.9, 1.1], "plant_drive_delay_ms": [0, 4]}
    fixed = {"duration_s": 4.0, "lift_start_s": 1.0, "settle_s": 1.0}
    seen = []
    rows = ballbot.scenario.sweep("lift-10kg-2dof", grid, out, seeds=2, fixed=fixed, heatmap="ball_error_max_m", progress=lambda d, t: seen.append((d, t)))
    assert len(rows) == 8 and seen[-1] == (8, 8)
    assert (rows[0]["plant_body_mass_scale"], rows[0]["plant_drive_delay_ms"], rows[0]["seed"]) == ("0.9", "0", 0)
    # A row is the single run of its overrides and seed, bit for bit.
    r = rows[5]
    single = ballbot.scenario.run("lift-10kg-2dof", seed=r["seed"], plant_body_mass_scale=float(r["plant_body_mass_scale"]), plant_drive_delay_ms=float(r["plant_drive_delay_ms"]), **fixed)
    assert single["metrics"]["ball_error_max_m"] == r["metrics"]["ball_error_max_m"]
    assert out.exists() and out.with_suffix(".png").exists()
    # Nothing is run again on a resumed sweep.
    seen.clear()
    again = ballbot.scenario.sweep("lift-10kg-2dof", grid, out, seeds=2, fixed=fixed, progress=lambda d, t: seen.append((d, t)))
    assert again == rows and seen == [(8, 8)]
    with pytest.raises(ballbot.ScenarioError, match="no_such_key"):
        ballbot.scenario.sweep("lift-10kg-2dof", {"no_such_key": [1]}, tmp_path / "bad.csv")


def test_a_random_sweep_is_a_latin_hypercube_fixed_by_its_seed_and_its_rows_are_single_runs(tmp_path):
    fixed = {"duration_s": 4.0, "lift_start_s": 1.0, "settle_s": 1.0}
    random = {"plant_body_mass_scale": (0.9, 1.1), "plant_drive_delay_ms": (0.0, 6.0)}
    rows = ballbot.sweep("lift-10kg-2dof", out=tmp_path / "a.csv", random=random, points=3, design_seed=4, seeds=1, fixed=fixed, heatmap="ball_error_max_m")
    same = ballbot.sweep("lift-10kg-2dof", out=tmp_path / "b.csv", random=random, points=3, design_seed=4, seeds=1, fixed=fixed)
    assert same == rows and (tmp_path / "a.png").read_bytes()[:4] == b"\x89PNG"
    masses = sorted(float(r["plant_body_mass_scale"]) for r in rows)
    assert [int((m - 0.9) / 0.2 * 3) for m in masses] == [0, 1, 2], "one point per stratum"
    r = rows[1]
    single = ballbot.scenario.run("lift-10kg-2dof", seed=0, plant_body_mass_scale=float(r["plant_body_mass_scale"]), plant_drive_delay_ms=float(r["plant_drive_delay_ms"]), **fixed)
    assert single["metrics"] == r["metrics"]
    other = ballbot.sweep("lift-10kg-2dof", out=tmp_path / "c.csv", random=random, points=3, design_seed=5, seeds=1, fixed=fixed)
    assert [r["plant_body_mass_scale"] for r in other] != [r["plant_body_mass_scale"] for r in rows]
    with pytest.raises(ballbot.ScenarioError, match="not both"):
        ballbot.sweep("lift-10kg-2dof", {"payload_kg": [1.0]}, tmp_path / "d.csv", random=random, points=3)
    with pytest.raises(ballbot.ScenarioError, match="lo < hi"):
        ballbot.sweep("lift-10kg-2dof", out=tmp_path / "e.csv", random={"payload_kg": (2.0, 1.0)}, points=3)
