"""core/ must never import bpy: import every module in a fresh interpreter and check."""

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_core_never_imports_bpy():
    modules = sorted(
        ".".join(p.relative_to(REPO).with_suffix("").parts)
        for p in (REPO / "core").rglob("*.py")
        if p.name != "__main__.py"
    )
    assert "core.skeleton" in modules
    code = (
        "import importlib, sys\n"
        f"for name in {modules!r}:\n"
        "    importlib.import_module(name)\n"
        "assert 'bpy' not in sys.modules, 'bpy was imported'\n"
        "print(len(sys.modules))\n"
    )
    subprocess.run([sys.executable, "-c", code], cwd=REPO, check=True, timeout=300)
    text = "\n".join(p.read_text() for p in (REPO / "core").rglob("*.py"))
    assert "import bpy" not in text and "from bpy" not in text
