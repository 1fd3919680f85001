"""The add-on on the bpy 5.0 wheel: tools/bpy5_smoke.py (register, unregister,
register; Add NIFTY Character; a library chair; Generate Sit keyed as a slotted Action,
read through the 5.0 API; the character's own animation untouched; Push to NLA), run in
its own venv, .venv-bpy5/ (``./nifty.sh smoke-bpy5`` makes it; ``./nifty.sh test`` does
too), because one Python cannot import two bpy wheels."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
BPY5_PYTHON = REPO / ".venv-bpy5" / "bin" / "python"
SCRIPT = REPO / "tools" / "bpy5_smoke.py"


@pytest.mark.skipif(not BPY5_PYTHON.exists(),
                    reason=".venv-bpy5 does not exist (./nifty.sh test makes it unless NIFTY_NO_BPY5 is set; "
                           "so does ./nifty.sh smoke-bpy5)")
def test_addon_on_bpy_5_0():
    env = dict(os.environ)
    # The script picks the generator itself (the CMU stand-in, tests/addon/addon_standin.py,
    # where ../shared/mocap/cmu is, else the real model).
    env.setdefault("OMP_NUM_THREADS", "1")
    out = subprocess.run([str(BPY5_PYTHON), str(SCRIPT)], cwd=REPO, env=env, capture_output=True,
                         text=True, timeout=600)
    lines = out.stdout.strip().splitlines()
    assert lines, f"no output (exit {out.returncode}); stderr:\n{out.stderr[-3000:]}"
    try:
        result = json.loads(lines[-1])
    except json.JSONDecodeError:
        pytest.fail(f"last line is not JSON (exit {out.returncode}): {lines[-1]!r}\nstderr:\n{out.stderr[-3000:]}")
    detail = {k: result.get(k) for k in ("bpy", "generator", "stage", "failed", "error", "traceback")}
    assert out.returncode == 0 and result["ok"], json.dumps(detail, indent=1)
    assert result["bpy"].startswith("5.")
    assert result["keyed_bones"] >= 22 and not result["legacy_action_fcurves_attr"]
