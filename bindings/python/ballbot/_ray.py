"""The Ray backend of sweeps: ``ballbot.sweep(..., backend="ray")``, and ``ballbot sweep
--backend ray``, which runs ``python3 -m ballbot._ray`` with the sweep's description.

The plan, the journal, the table and the PNG stay in the native :class:`SweepPlan`, the same
code as the local backend's; each row still to run becomes one Ray task calling the native row
runner :func:`sweep_run_row`, so a row's metrics are the same bits wherever it ran. Finished rows
are journalled as they arrive (``ray.wait``), so an interrupted sweep resumes with the rows it
has. Every task reports its worker's ballbot version, and a worker running another version
stops the sweep: its rows would not be this version's rows.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

from . import __version__
from ._native import ScenarioError, SweepPlan, sweep_run_row
from ._progress import reporter

__all__ = ["run", "main"]

# Exit codes of ``python3 -m ballbot._ray``, as ``ballbot``'s: 2 for bad input (a bad sweep, a
# missing package, an unreachable cluster), 1 for any other failure.
EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2


def _row(scenario: str, overrides: List[str], seed: int) -> Tuple[str, Dict[str, Any]]:
    """One row on a Ray worker: the worker's ballbot version, and the row's metrics."""
    return __version__, sweep_run_row(scenario, overrides, seed)


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as e:
        raise ImportError("the Ray backend needs the ray package: pip install 'ballbot[ray]'") from e
    return ray


def run(
    plan: SweepPlan,
    *,
    address: Optional[str] = None,
    jobs: int = 0,
    progress: Any = None,
) -> None:
    """Run the rows ``plan`` has still to run as Ray tasks, journalling each as it finishes.

    Joins the cluster at ``address`` (``ray.init(address=...)``) or, without one, starts a
    local Ray of ``jobs`` CPUs (0: every core) and stops it at the end; a Ray already
    initialised in this process is used as it is. At most two tasks per cluster CPU are in
    flight, so that a large sweep does not queue all its rows at once.
    """
    ray = _import_ray()
    # None, a bool, a callable progress(done, total) or a tqdm-like object (ballbot._progress).
    report = reporter(progress, desc=f"sweep {plan.scenario} (ray)", unit="rows")
    complete = False
    started = not ray.is_initialized()
    if started:
        if address is not None:
            ray.init(address=address)
        else:
            ray.init(num_cpus=jobs or None, include_dashboard=False)
    try:
        task = ray.remote(num_cpus=1)(_row)
        scenario, total = plan.scenario, plan.total
        if report is not None:
            report(plan.done, total)
        todo = iter(plan.todo())
        window = 2 * max(1, int(ray.cluster_resources().get("CPU", 1)))
        pending: Dict[Any, int] = {}

        def submit() -> None:
            while len(pending) < window:
                item = next(todo, None)
                if item is None:
                    return
                index, overrides, seed = item
                pending[task.remote(scenario, overrides, seed)] = index

        submit()
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                index = pending.pop(ref)
                version, metrics = ray.get(ref)
                if version != __version__:
                    raise ScenarioError(
                        f"a Ray worker runs ballbot {version} and this driver ballbot {__version__}: "
                        "install the same ballbot on every node"
                    )
                plan.record(index, metrics)
                if report is not None:
                    report(plan.done, total)
            submit()
        complete = True
    finally:
        if report is not None:
            report.close(complete)
        if started:
            ray.shutdown()


class _Progress:
    """A progress bar on a terminal, or a line every tenth of the rows elsewhere."""

    def __init__(self, name: str, quiet: bool) -> None:
        self.prefix = f"sweep {name} (ray)"
        self.quiet = quiet
        self.tty = sys.stderr.isatty()
        self.start = time.monotonic()
        self.shown = -1

    def __call__(self, done: int, total: int) -> None:
        if self.quiet:
            return
        elapsed = time.monotonic() - self.start
        if self.tty:
            filled = 40 * done // max(total, 1)
            bar = "=" * filled + (">" if filled < 40 else "") + " " * max(0, 39 - filled)
            end = "\n" if done == total else ""
            sys.stderr.write(f"\r{self.prefix} [{bar}] {done}/{total} rows, {elapsed:.0f}s elapsed{end}")
            sys.stderr.flush()
            return
        tenth = 10 * done // max(total, 1)
        if tenth != self.shown:
            self.shown = tenth
            print(f"{self.prefix}: {done}/{total} rows, {elapsed:.0f}s elapsed", file=sys.stderr, flush=True)


def main(argv: Optional[List[str]] = None) -> int:
    """``python3 -m ballbot._ray``: the Ray driver of ``ballbot sweep --backend ray``."""
    p = argparse.ArgumentParser(prog="python3 -m ballbot._ray", description=main.__doc__)
    p.add_argument("--spec", required=True, help="the sweep's identity (JSON), as ballbot sweep writes it")
    p.add_argument("--out", required=True, help="the CSV table (its journal is OUT.journal)")
    p.add_argument("--heatmap", help="the metric whose mean over the seeds the PNG shows")
    p.add_argument("--jobs", type=int, default=0, help="CPUs of a local Ray (0: every core)")
    p.add_argument("--address", help="the Ray cluster to join")
    p.add_argument("--expect-version", help="the ballbot version of the caller")
    p.add_argument("--quiet", action="store_true", help="no progress")
    a = p.parse_args(argv)
    if a.expect_version is not None and a.expect_version != __version__:
        print(f"error: ballbot {a.expect_version} asked, but this Python has ballbot {__version__}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        plan = SweepPlan.from_spec(a.spec, a.out)
        run(plan, address=a.address, jobs=a.jobs, progress=_Progress(plan.scenario, a.quiet))
        rows = plan.finish(a.heatmap)
    except KeyboardInterrupt:
        print(f"\ninterrupted: {a.out}.journal keeps the finished rows", file=sys.stderr)
        return 130
    except (ImportError, ScenarioError, ValueError, TypeError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception as e:  # a Ray failure: said in one line, not as a traceback
        print(f"error: the Ray sweep failed: {type(e).__name__}: {e}", file=sys.stderr)
        return EXIT_FAILED
    print(f"{a.out}: {len(rows)} rows")
    if a.heatmap is not None:
        seeds = json.loads(a.spec).get("seeds")
        print(f"{Path(a.out).with_suffix('.png')}: mean {a.heatmap} over {seeds} seeds")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
