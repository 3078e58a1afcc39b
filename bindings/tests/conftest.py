"""What the test modules share: scripts/check_example_robot_data.py as a module, the one
comparison with Pinocchio (bindings/tests/test_model.py and test_example_robot_data.py)."""

import importlib.util
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def pinocchio_comparison():
    """scripts/check_example_robot_data.py, imported once."""
    name = "check_example_robot_data"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, REPO / "scripts" / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # dataclasses look their module up there
        spec.loader.exec_module(module)
    return sys.modules[name]
