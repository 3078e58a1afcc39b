"""What the test modules share: the repository's scripts as modules, so that a test calls the
script's code rather than a copy of it (the one comparison with Pinocchio in
scripts/check_example_robot_data.py, the frame-tree composition of scripts/live_view_snapshot.py)."""

import importlib.util
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def script(name):
    """scripts/`name`.py, imported once."""
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, REPO / "scripts" / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # dataclasses look their module up there
        spec.loader.exec_module(module)
    return sys.modules[name]


def pinocchio_comparison():
    """scripts/check_example_robot_data.py."""
    return script("check_example_robot_data")
