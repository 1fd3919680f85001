"""What the developer tools borrow from the tests' shared helpers (tests/addon/*.py),
loaded by file path: the tests are no package, and no tool changes sys.path for them."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

TESTS_ADDON = Path(__file__).resolve().parents[1] / "tests" / "addon"


def load_test_helper(name: str):
    """tests/addon/<name>.py as the module ``name``."""
    spec = importlib.util.spec_from_file_location(name, TESTS_ADDON / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # (dataclasses look their module up)
    spec.loader.exec_module(module)
    return module
