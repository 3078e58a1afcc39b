"""The type stubs bindings/python/ballbot/_native.pyi match the extension: mypy's stubtest
compares every name, signature and default of the installed ``ballbot._native`` with them.
Items no stub can describe are in stubtest_allowlist.txt beside this file, each with its reason."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ALLOWLIST = Path(__file__).with_name("stubtest_allowlist.txt")


def test_stubtest_passes_on_the_native_module(tmp_path):
    pytest.importorskip("mypy.stubtest", reason="mypy is in the `test` extra of bindings/pyproject.toml")
    cmd = [sys.executable, "-m", "mypy.stubtest", "ballbot._native", "--allowlist", str(ALLOWLIST)]
    cmd += ["--mypy-config-file", str(tmp_path / "none.ini")]
    (tmp_path / "none.ini").write_text("[mypy]\n")
    # Run outside the repository, so that the installed package (not bindings/python) is checked.
    r = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"stubtest failed:\n{r.stdout}\n{r.stderr}"
