"""ballbot.plan: the whole-body planner from Python (dict or TOML task)."""

import numpy as np
import pytest

import ballbot


def base_task(horizon=30):
    return {"horizon": horizon, "dt": 0.1, "weights": {"base": [100.0, 100.0]}, "targets": {"base": [0.4, 0.2]}}


def test_plan_from_a_dict_reaches_the_base_target_and_ends_at_rest():
    seen = []
    p = ballbot.plan(base_task(), on_iteration=seen.append)
    assert p["q"].shape == (31, 19) and p["h"].shape == (31, 6) and p["ee_right"].shape == (31, 3)
    assert abs(p["q"][-1, 0] - 0.4) < 0.05 and abs(p["q"][-1, 1] - 0.2) < 0.05
    assert np.all(np.abs(p["h"][-1]) < 1e-6)
    assert p["violation"] < 1e-6
    assert len(seen) == p["iterations"] + 1 and seen[0]["iteration"] == 0


def test_plan_from_toml_text():
    text = "horizon = 30\ndt = 0.1\n[weights]\nbase = [100.0, 100.0]\n[targets]\nbase = [0.4, 0.2]\n"
    a = ballbot.plan(text)
    b = ballbot.plan(base_task())
    np.testing.assert_allclose(a["q"], b["q"])


@pytest.mark.parametrize(
    "change, message",
    [
        ({"horizon": 0}, "N = 0"),
        ({"targets": {"base": [50.0, 0.0]}}, "unreachable"),
        ({"weights": {"base": [0.0, 0.0]}}, "contradictory"),
    ],
)
def test_bad_tasks_raise_plan_error(change, message):
    task = base_task()
    task.update(change)
    with pytest.raises(ballbot.PlanError, match=message):
        ballbot.plan(task)


def test_a_wrong_type_is_a_type_error():
    with pytest.raises(TypeError):
        ballbot.plan(42)
