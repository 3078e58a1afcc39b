"""The thesis experiments as named scenarios, run on the built-in simulator through the
controller's executive: the same runner as ``ballbot scenario run`` (SPEC.md section 6).

Example::

    import ballbot.scenario

    ballbot.scenario.list()                                  # ['lift-10kg-2dof', ...]
    r = ballbot.scenario.run("lift-10kg-2dof", payload_kg=12.5, seed=3)
    r["metrics"]["ball_error_max_m"], r["metrics"]["mass_estimate_kg"]
    r["series"]["t"], r["series"]["ball_x"]                  # float64 arrays, one per 2 ms tick
    ballbot.scenario.run("lift-10kg-2dof", com_compensation=False)   # the ablation

Every physical parameter, gain, payload, timing and noise switch of a scenario is an override
(``describe(name)["params"]`` lists them with defaults, ranges and units). An unknown key, a
value of the wrong type or one outside its physical range raises
:class:`ballbot.ScenarioError` (a ``ValueError``) naming the key; for an unknown key the
message lists the valid ones. A fall is a result (``metrics["fell"]``), not an error.
"""

from __future__ import annotations

from os import PathLike
from typing import Any, Dict, List, Optional, Tuple, Union

from ._native import ScenarioError, SweepPlan, scenario_describe, scenario_list, scenario_run
from ._progress import ProgressArg

__all__ = ["ScenarioError", "SweepPlan", "describe", "list", "run", "sweep"]

_Path = Union[str, "PathLike[str]"]


def list() -> List[str]:  # noqa: A001 - the SPEC's name, shadowing the builtin inside this module only
    """Names of the scenarios, in catalogue order."""
    return scenario_list()


def describe(name: str) -> Dict[str, Any]:
    """The scenario ``name``: ``thesis`` (section, figure), ``summary``, ``target`` (the thesis
    figure to match or beat) and ``params`` (key -> ``default``, ``min``, ``max``, ``unit``,
    ``help``). Raises :class:`ScenarioError` for an unknown scenario, listing the known ones."""
    return scenario_describe(name)


def run(
    name: str,
    *,
    mcap: Optional[_Path] = None,
    plot: Optional[_Path] = None,
    progress: ProgressArg = None,
    **overrides: Union[bool, int, float, str],
) -> Dict[str, Any]:
    """Run scenario ``name`` with keyword overrides and return its result.

    The result is a dict: ``"name"``; ``"metrics"`` (``fell``, ``duration_s``,
    ``ball_error_max_m``, ``ball_error_steady_m``, ``lean_max_deg``, ``lean_final_deg``,
    ``mass_true_kg``, and the scenario's own, e.g. ``mass_estimate_kg``); ``"series"``
    (channel -> float64 array, one sample per 2 ms control tick: ``t``, ``ball_x``,
    ``ball_ref_x``, ``ball_err_x``, ``lean_x``, ``lean_cmd_x``, ``tilt``, ``yaw``,
    ``payload_kg``, ``payload_est_kg``, ``com_lean_x`` (the COM-lean phi_m), ``q_<joint>`` and
    ``q_<joint>_ref``, ...);
    ``"params"`` (every parameter as run, key -> text).

    ``mcap`` writes the MCAP log of every tick, ``plot`` the PNG. ``progress`` is told the
    simulated seconds run, once a simulated second and ``(duration, duration)`` at the end (a
    fall included): ``None``/``False`` silent, a callable ``progress(done, total)``, a tqdm-like
    object (``.update(n)``), or ``True`` for a tqdm bar (a line on ``sys.stderr`` without
    tqdm); an exception it raises stops the run and propagates (see ``ballbot._progress``).
    The GIL is released while the scenario runs (and taken for each report).
    """
    return scenario_run(name, mcap=mcap, plot=plot, progress=progress, **overrides)


def sweep(
    name: str,
    grid: Optional[Dict[str, List[Any]]] = None,
    out: Optional[_Path] = None,
    *,
    random: Optional[Dict[str, Tuple[float, float]]] = None,
    points: Optional[int] = None,
    design_seed: int = 0,
    seeds: int = 10,
    fixed: Optional[Dict[str, Any]] = None,
    heatmap: Optional[str] = None,
    jobs: int = 0,
    progress: ProgressArg = None,
    backend: str = "local",
    address: Optional[str] = None,
) -> List[Dict[str, Any]]:
    """Run scenario ``name`` over every combination of ``grid`` (parameter -> values; the plant's
    model errors ``plant_*`` included), or over the random design ``random`` (parameter ->
    ``(lo, hi)``: a Latin hypercube of ``points`` points drawn from ``design_seed``; not with a
    grid), times seeds ``0..seeds``, with the ``fixed`` overrides, as ``ballbot sweep`` does.

    ``backend="local"`` runs the rows on ``jobs`` threads (0: every core); ``backend="ray"`` runs
    them as Ray tasks (``pip install ballbot[ray]``) on the cluster at ``address``, or on a local
    Ray of ``jobs`` CPUs (0: every core), with the same results bit for bit. Writes the CSV table
    ``out`` (resumed from ``out.journal`` after an interruption) and, with ``heatmap``, a PNG
    beside it of that metric's mean over the seeds (a heatmap of a grid, a scatter of a random
    design). ``progress`` is told the rows done as they finish, as in :func:`run` (a callable
    ``progress(done, total)``, a tqdm-like object or ``True``); an exception it raises stops the
    sweep (rows running finish and are journalled, so it resumes) and propagates. Returns the
    rows in row order:
    the swept values (as text), ``seed`` and ``metrics``."""
    if out is None:
        raise TypeError("sweep() needs out, the CSV table to write")
    if backend not in ("local", "ray"):
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    if address is not None and backend != "ray":
        raise ValueError("address names a Ray cluster: it needs backend='ray'")
    plan = SweepPlan(name, out, grid=grid, random=random, points=points, design_seed=design_seed, seeds=seeds, fixed=fixed)
    if backend == "ray":
        from . import _ray

        _ray.run(plan, address=address, jobs=jobs, progress=progress)
    else:
        plan.run_local(jobs, progress)
    return plan.finish(heatmap)
