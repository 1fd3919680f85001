#!/usr/bin/env python3
"""Build the NIFTY Blender extension (.zip) with Blender's own extension tool.

What it does, in order:

1. stages the package in ``dist/stage/``: the add-on (``nifty_blender/``) at the
   package root, ``blender_manifest.toml`` beside it, and ``core`` vendored as the
   private sub-package ``_nifty_core`` (its absolute ``core.`` imports rewritten to
   relative ones, so it cannot clash with another extension's top-level ``core`` in
   Blender's shared site-packages); the model weights (``core/weights``) and the body
   template travel inside it; the command-line parts of core are left out;
2. downloads the wheels the add-on needs (torch CPU, trimesh, scipy, rtree; Blender
   ships numpy) for each platform into ``wheels/`` with ``pip download`` and lists them
   in the staged manifest (``--no-wheels`` skips this; ``--wheel-dir`` uses wheels you
   already have);
3. runs ``blender_ext.py build`` (the ``bl_pkg`` command-line script that ships inside
   Blender and inside the ``bpy`` wheel; ``--split-platforms`` when building for several
   platforms), then ``blender_ext.py validate`` on every .zip it made.

Examples::

    python build.py                       # this machine's platform -> dist/nifty-0.1.0-linux_x64.zip
    python build.py --platform linux-x64 --platform windows-x64 --platform macos-arm64
    python build.py --no-wheels           # quick: code, weights and body only
    python build.py --blender-ext /path/to/blender/4.5/tools/addons_core/bl_pkg/cli/blender_ext.py
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

REPO = Path(__file__).resolve().parent
VENDOR_NAME = "_nifty_core"
CORE_EXCLUDE = ("cli.py", "__main__.py", "commands", "__pycache__")
# weights the add-on never loads (the time-reversed motion model only makes training data)
WEIGHTS_EXCLUDE = ("humor",)
ADDON_EXCLUDE = ("__pycache__",)

# Blender platform -> pip --platform tags (newest first) for the wheels we bundle.
PIP_PLATFORMS = {
    "linux-x64": ["manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64"],
    "linux-arm64": ["manylinux_2_28_aarch64", "manylinux_2_17_aarch64", "manylinux2014_aarch64"],
    "windows-x64": ["win_amd64"],
    "macos-arm64": ["macosx_11_0_arm64", "macosx_12_0_arm64", "macosx_14_0_arm64"],
    "macos-x64": ["macosx_10_9_x86_64", "macosx_10_12_x86_64", "macosx_11_0_x86_64"],
}
# What the add-on needs beyond Blender's own Python (which has numpy). Pinned like
# pyproject.toml. torch's CPU build: on Linux/Windows from the PyTorch CPU index.
WHEEL_REQUIREMENTS = ["torch==2.13.0", "trimesh==5.2.5", "scipy==1.17.1", "rtree==1.4.1"]
TORCH_CPU_INDEX = "https://download.pytorch.org/whl/cpu"
PYTHON_VERSION = "3.11"  # Blender 4.2-4.5 ship Python 3.11


def this_platform() -> str:
    import platform

    system = {"darwin": "macos"}.get(platform.system().lower(), platform.system().lower())
    machine = {"x86_64": "x64", "amd64": "x64", "aarch64": "arm64"}.get(platform.machine().lower(),
                                                                          platform.machine().lower())
    return f"{system}-{machine}"


def find_blender_ext(explicit: str | None) -> Path:
    """The ``blender_ext.py`` command-line tool: given, or found inside the bpy wheel."""
    if explicit:
        return Path(explicit)
    try:
        import importlib.util

        spec = importlib.util.find_spec("bpy")
    except (ImportError, ValueError):
        spec = None
    roots = []
    if spec is not None and spec.submodule_search_locations:
        roots += [Path(p) for p in spec.submodule_search_locations]
    for root in roots:
        for path in sorted(root.glob("*/tools/addons_core/bl_pkg/cli/blender_ext.py")):
            return path
    raise SystemExit(
        "build.py: cannot find Blender's extension tool (bl_pkg/cli/blender_ext.py). Install the bpy wheel "
        "(pip install bpy==4.5.*) or pass --blender-ext PATH (it lives in Blender's "
        "<version>/tools/addons_core/bl_pkg/cli/).")


_IMPORT_FROM = re.compile(r"^(\s*)from core((?:\.\w+)*) import ", re.M)
_IMPORT_PLAIN = re.compile(r"^(\s*)import core((?:\.\w+)+)(\s+as\s+\w+)?\s*$", re.M)


def rewrite_core_imports(text: str, depth: int) -> str:
    """``from core.a.b import c`` -> ``from ..a.b import c`` for a module ``depth``
    packages below the vendored root (0: a module directly in it)."""
    dots = "." * (depth + 1)

    def from_sub(m):
        return f"{m.group(1)}from {dots}{m.group(2).lstrip('.')} import " if m.group(2) else \
            f"{m.group(1)}from {dots} import "

    def plain_sub(m):
        parts = m.group(2).lstrip(".").split(".")
        alias = m.group(3) or f" as {parts[-1]}"
        head = ".".join(parts[:-1])
        return f"{m.group(1)}from {dots}{head} import {parts[-1]}{alias}"

    text = _IMPORT_FROM.sub(from_sub, text)
    text = _IMPORT_PLAIN.sub(plain_sub, text)
    leftover = re.search(r"^\s*(?:from|import) core\b", text, re.M)
    if leftover:
        raise SystemExit(f"build.py: cannot rewrite the import {leftover.group(0).strip()!r}")
    return text


def stage(out: Path) -> Path:
    if out.exists():
        shutil.rmtree(out)
    shutil.copytree(REPO / "nifty_blender", out, ignore=shutil.ignore_patterns(*ADDON_EXCLUDE))
    vendored = out / VENDOR_NAME
    core_ignore = shutil.ignore_patterns(*CORE_EXCLUDE)

    def ignore(folder: str, names: list[str]) -> set[str]:
        left_out = set(core_ignore(folder, names))
        if Path(folder) == REPO / "core" / "weights":
            left_out |= set(WEIGHTS_EXCLUDE) & set(names)
        return left_out

    shutil.copytree(REPO / "core", vendored, ignore=ignore)
    for path in vendored.rglob("*.py"):
        depth = len(path.relative_to(vendored).parts) - 1
        path.write_text(rewrite_core_imports(path.read_text(encoding="utf-8"), depth), encoding="utf-8")
    shutil.copy2(REPO / "blender_manifest.toml", out / "blender_manifest.toml")
    return out


def download_wheels(staged: Path, platforms: list[str], wheel_dir: str | None) -> list[str]:
    dest = staged / "wheels"
    dest.mkdir(exist_ok=True)
    for plat in platforms:
        if plat not in PIP_PLATFORMS:
            raise SystemExit(f"build.py: unknown platform {plat!r}; one of {', '.join(PIP_PLATFORMS)}")
        cmd = [sys.executable, "-m", "pip", "download", "--only-binary=:all:", "--no-deps",
               "--python-version", PYTHON_VERSION, "--dest", str(dest)]
        for tag in PIP_PLATFORMS[plat]:
            cmd += ["--platform", tag]
        if wheel_dir:
            cmd += ["--no-index", "--find-links", wheel_dir]
        elif not plat.startswith("macos"):
            cmd += ["--extra-index-url", TORCH_CPU_INDEX]
        print("build.py:", " ".join(cmd + WHEEL_REQUIREMENTS), flush=True)
        subprocess.run(cmd + WHEEL_REQUIREMENTS, check=True)
    return sorted(f"./wheels/{p.name}" for p in dest.glob("*.whl"))


def write_manifest(staged: Path, wheels: list[str], platforms: list[str]) -> None:
    path = staged / "blender_manifest.toml"
    text = path.read_text(encoding="utf-8")
    tomllib.loads(text)  # a broken manifest fails here, not inside Blender
    listed = "wheels = [\n" + "".join(f'  "{w}",\n' for w in wheels) + "]" if wheels else "wheels = []"
    text = re.sub(r"^wheels\s*=\s*\[[^\]]*\]", listed, text, flags=re.M)
    if not wheels:  # no wheels: drop the key (an empty list is not a wheel list)
        text = re.sub(r"^wheels = \[\]\n", "", text, flags=re.M)
    plats = "platforms = [" + ", ".join(f'"{p}"' for p in platforms) + "]"
    text = re.sub(r"^platforms\s*=\s*\[[^\]]*\]", plats, text, flags=re.M)
    tomllib.loads(text)
    path.write_text(text, encoding="utf-8")


def run_tool(tool: Path, *args: str) -> str:
    cmd = [sys.executable, str(tool), *args]
    print("build.py:", " ".join(cmd), flush=True)
    r = subprocess.run(cmd, capture_output=True, text=True)
    sys.stdout.write(r.stdout)
    if r.returncode != 0:
        sys.stderr.write(r.stderr)
        raise SystemExit(f"build.py: {args[0]} failed (exit {r.returncode})")
    return r.stdout


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--platform", action="append", choices=sorted(PIP_PLATFORMS),
                   help=f"Blender platform to build for (repeatable; default: this machine, {this_platform()})")
    p.add_argument("--no-wheels", action="store_true", help="bundle no wheels (the user installs torch etc.)")
    p.add_argument("--wheel-dir", help="take the wheels from this folder instead of the package index")
    p.add_argument("--output-dir", default=str(REPO / "dist"), help="where the .zip files go (default: dist/)")
    p.add_argument("--stage-dir", default=str(REPO / "dist" / "stage"), help="staging folder (default: dist/stage)")
    p.add_argument("--blender-ext", help="path to Blender's bl_pkg/cli/blender_ext.py (default: from the bpy wheel)")
    args = p.parse_args(argv)

    platforms = args.platform or [this_platform()]
    tool = find_blender_ext(args.blender_ext)
    staged = stage(Path(args.stage_dir))
    wheels = [] if args.no_wheels else download_wheels(staged, platforms, args.wheel_dir)
    manifest = tomllib.loads((REPO / "blender_manifest.toml").read_text(encoding="utf-8"))
    write_manifest(staged, wheels, platforms if wheels else manifest.get("platforms", platforms))
    out = Path(args.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    before = set(out.glob("*.zip"))
    build_args = ["build", "--source-dir", str(staged), "--output-dir", str(out)]
    if wheels and len(platforms) > 1:
        build_args.append("--split-platforms")
    elif wheels:
        build_args += ["--output-filepath",
                       str(out / f"{manifest['id']}-{manifest['version']}-{platforms[0].replace('-', '_')}.zip")]
    run_tool(tool, *build_args)
    made = sorted(set(out.glob("*.zip")) - before) or sorted(out.glob(f"{manifest['id']}-{manifest['version']}*.zip"))
    for z in made:
        run_tool(tool, "validate", str(z))
        print(f"build.py: built and validated {z} ({z.stat().st_size / 1e6:.1f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
