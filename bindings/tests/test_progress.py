"""The one ``progress=`` protocol of the long calls (ballbot._progress): ``scenario.run``
(simulated seconds), ``sweep`` (rows) and ``plan`` (SQP iterations) each take None/False, a
callable ``progress(done, total)``, a tqdm-like object or True, and an exception raised in the
callback stops the call and propagates."""

from __future__ import annotations

import sys

import pytest

import ballbot

SHORT = {"duration_s": 2.0}
FIXED = {"duration_s": 2.0, "lift_start_s": 0.5, "settle_s": 0.5}


class FakeBar:
    """A tqdm-like object: ``update(n)`` and a ``total`` still to be set."""

    def __init__(self) -> None:
        self.total = None
        self.updates: list = []
        self.closed = False

    def update(self, n=1) -> None:
        self.updates.append(n)

    def close(self) -> None:
        self.closed = True


class Stop(Exception):
    pass


def assert_rises_to_total(seen, total):
    assert seen, "the callback was never called"
    dones = [d for d, _ in seen]
    assert all(b >= a for a, b in zip(dones, dones[1:])), dones
    assert all(t == total for _, t in seen)
    assert seen[-1] == (total, total)


def test_scenario_progress_callable_gets_simulated_seconds_up_to_the_duration():
    seen = []
    ballbot.scenario.run("single-arm-extension", progress=lambda d, t: seen.append((d, t)), **SHORT)
    assert_rises_to_total(seen, 2.0)
    assert len(seen) >= 2  # once a simulated second, and the end


def test_scenario_progress_tqdm_like_gets_updates_summing_to_the_duration():
    bar = FakeBar()
    ballbot.scenario.run("single-arm-extension", progress=bar, **SHORT)
    assert bar.total == 2.0
    assert sum(bar.updates) == pytest.approx(2.0, abs=1e-9) and all(n > 0 for n in bar.updates)
    assert not bar.closed, "a bar the caller made is the caller's to close"


def test_scenario_progress_exception_stops_the_run_and_propagates():
    calls = []

    def boom(done, total):
        calls.append(done)
        raise Stop("from the callback")

    with pytest.raises(Stop, match="from the callback"):
        ballbot.scenario.run("single-arm-extension", progress=boom, duration_s=4.0)
    assert calls == [pytest.approx(1.0, abs=0.01)], "the run must stop at the first report"


def test_progress_true_without_tqdm_prints_to_python_stderr(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "tqdm", None)
    monkeypatch.setitem(sys.modules, "tqdm.auto", None)
    ballbot.scenario.run("single-arm-extension", progress=True, **SHORT)
    err = capsys.readouterr().err
    assert "single-arm-extension" in err and "2.0 / 2.0" in err, err


def test_progress_false_and_none_are_silent(capsys):
    for off in (False, None):
        ballbot.scenario.run("single-arm-extension", progress=off, duration_s=1.0)
    assert capsys.readouterr().err == ""


def test_a_bad_progress_object_is_a_type_error():
    with pytest.raises(TypeError, match="progress"):
        ballbot.scenario.run("single-arm-extension", progress=3, duration_s=1.0)


def test_sweep_progress_callable_tqdm_like_and_exception(tmp_path):
    grid = {"plant_drive_delay_ms": [0, 4]}
    seen = []
    ballbot.sweep("lift-10kg-2dof", grid, tmp_path / "a.csv", seeds=1, fixed=FIXED, jobs=2, progress=lambda d, t: seen.append((d, t)))
    assert_rises_to_total(seen, 2)
    assert seen[0] == (0, 2)
    bar = FakeBar()
    ballbot.sweep("lift-10kg-2dof", grid, tmp_path / "b.csv", seeds=1, fixed=FIXED, jobs=1, progress=bar)
    assert bar.total == 2 and sum(bar.updates) == 2

    def boom(done, total):
        if done >= 1:
            raise Stop("row")

    with pytest.raises(Stop, match="row"):
        ballbot.sweep("lift-10kg-2dof", {"plant_drive_delay_ms": [0, 2, 4]}, tmp_path / "c.csv", seeds=1, fixed=FIXED, jobs=1, progress=boom)
    # The interrupted sweep resumes from its journal: the finished row is not run again.
    seen.clear()
    rows = ballbot.sweep("lift-10kg-2dof", {"plant_drive_delay_ms": [0, 2, 4]}, tmp_path / "c.csv", seeds=1, fixed=FIXED, jobs=1, progress=lambda d, t: seen.append((d, t)))
    assert len(rows) == 3 and seen[0] == (1, 3) and seen[-1] == (3, 3)


def test_plan_progress_counts_iterations_and_on_iteration_gets_the_dicts():
    task = {"horizon": 20, "dt": 0.1, "weights": {"base": [100.0, 100.0]}, "targets": {"base": [0.3, 0.1]}}
    seen, its = [], []
    p = ballbot.plan(task, progress=lambda d, t: seen.append((d, t)), on_iteration=its.append)
    total = seen[-1][1]
    assert total > p["iterations"]
    assert_rises_to_total(seen, total)
    assert [d for d, _ in seen[:-1]] == list(range(p["iterations"] + 1))
    assert [it["iteration"] for it in its] == list(range(p["iterations"] + 1))
    bar = FakeBar()
    ballbot.plan(task, progress=bar)
    assert bar.total == total and sum(bar.updates) == total
    with pytest.raises(Stop):
        ballbot.plan(task, progress=lambda d, t: (_ for _ in ()).throw(Stop("plan")))
