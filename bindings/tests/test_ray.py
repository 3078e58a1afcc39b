"""The Ray backend of sweeps on a local Ray of 2 CPUs: the same rows as the local backend, bit
for bit, resumed from the journal without running a finished row again, and the driver that
``ballbot sweep --backend ray`` runs."""

import json

import pytest

ray = pytest.importorskip("ray")

import ballbot  # noqa: E402
from ballbot import _ray  # noqa: E402

FIXED = {"duration_s": 4.0, "lift_start_s": 1.0, "settle_s": 1.0}
RANDOM = {"plant_body_mass_scale": (0.9, 1.1), "plant_drive_delay_ms": (0.0, 6.0)}


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False)
    yield
    ray.shutdown()


def _sweep(out, **kw):
    return ballbot.sweep("lift-10kg-2dof", out=out, random=RANDOM, points=2, design_seed=3, seeds=2, fixed=FIXED, **kw)


def test_ray_rows_are_the_local_rows_bit_for_bit_and_a_resume_runs_only_the_rest(tmp_path, local_ray):
    local = _sweep(tmp_path / "local.csv", jobs=2)
    assert len(local) == 4 and [r["seed"] for r in local] == [0, 1, 0, 1]
    on_ray = _sweep(tmp_path / "ray.csv", backend="ray", heatmap="ball_error_max_m")
    assert on_ray == local
    assert (tmp_path / "ray.csv").read_bytes() == (tmp_path / "local.csv").read_bytes()
    assert (tmp_path / "ray.png").read_bytes()[:4] == b"\x89PNG"
    # Interrupted after two rows: the resumed sweep runs the other two (a finished row run
    # again would be refused by the journal) and its rows are the whole sweep's.
    journal = tmp_path / "ray.csv.journal"
    lines = journal.read_text().splitlines()
    journal.write_text("\n".join(lines[:3]) + "\n")
    seen = []
    again = _sweep(tmp_path / "ray.csv", backend="ray", progress=lambda d, t: seen.append((d, t)))
    assert again == local
    assert seen == [(2, 4), (3, 4), (4, 4)]
    assert len(journal.read_text().splitlines()) == 5


def test_the_cli_driver_runs_a_described_sweep_on_ray_to_the_same_table(tmp_path, local_ray, capsys):
    plan = ballbot.scenario.SweepPlan("lift-10kg-2dof", tmp_path / "local.csv", random=RANDOM, points=2, design_seed=3, seeds=2, fixed=FIXED)
    spec = plan.spec
    assert json.loads(spec)["random"]["points"] == 2
    plan.run_local(2)
    plan.finish()
    argv = ["--spec", spec, "--out", str(tmp_path / "ray.csv"), "--quiet", "--expect-version", ballbot.__version__]
    assert _ray.main(argv) == _ray.EXIT_OK
    assert "ray.csv: 4 rows" in capsys.readouterr().out
    assert (tmp_path / "ray.csv").read_bytes() == (tmp_path / "local.csv").read_bytes()
    assert _ray.main(argv[:-1] + ["0.0.0-other"]) == _ray.EXIT_BAD_INPUT
    assert _ray.main(["--spec", "{}", "--out", str(tmp_path / "bad.csv")]) == _ray.EXIT_BAD_INPUT
    assert "error: the sweep's description" in capsys.readouterr().err
