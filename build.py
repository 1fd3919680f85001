#!/usr/bin/env python3
"""Build the NIFTY Blender extension (.zip) with Blender's own extension tool.

What it does, in order:

1. stages the package in ``dist/stage/``: the add-on (``nifty_blender/``) at the
   package root, ``blender_manifest.toml`` beside it, and ``core`` vendored as the
   private sub-package ``_nifty_core`` (its absolute ``core.`` imports rewritten to
   relative ones, so it cannot clash with another extension's top-level ``core`` in
   Blender's shared site-packages); the model weights (``core/weights``) and the body
   template travel inside it; the factory (``core/factory``: data, training, evaluation)
   and the command line are left out: the runtime alone ships;
2. collects the wheels the add-on needs (torch CPU, trimesh, scipy, rtree, and
   typing_extensions for torch; Blender ships numpy) for each platform into ``wheels/``
   and lists them in the staged manifest. Each wheel is taken from a local wheel folder first (``--wheel-dir``, then
   the folders in ``PIP_FIND_LINKS``), else downloaded with ``pip download``: torch for
   Linux from the PyTorch CPU index (``--torch-index``; PyPI's Linux torch is the CUDA
   build), everything else from your configured index (PyPI). ``--no-download`` uses the
   local folders only; ``--no-wheels`` skips this step;
3. runs ``blender_ext.py build`` (the ``bl_pkg`` command-line script that ships inside
   Blender and inside the ``bpy`` wheel): one platform with ``--output-filepath``,
   several with ``--output-dir`` and ``--split-platforms`` (one .zip per platform, each
   with its own wheels); then ``blender_ext.py validate`` on every .zip it made, and
   prints each .zip's path and size.

Examples::

    python build.py                       # this machine's platform -> dist/nifty-0.1.0-linux_x64.zip
    python build.py --wheel-dir ~/wheels  # take the wheels from a folder (no download for those there)
    python build.py --platform linux-x64 --platform windows-x64 --platform macos-arm64
    python build.py --no-wheels           # quick: code, weights and body only -> dist/nifty-0.1.0.zip
    python build.py --blender-ext /path/to/blender/4.5/scripts/addons_core/bl_pkg/cli/blender_ext.py
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
import urllib.parse
from pathlib import Path

REPO = Path(__file__).resolve().parent
VENDOR_NAME = "_nifty_core"
# The runtime only: the factory (training data, training, evaluation) and the command
# line never run inside Blender (tests/runtime/test_layers.py: the runtime never imports them).
CORE_EXCLUDE = ("cli.py", "__main__.py", "commands", "factory", "__pycache__")
# weights the add-on never loads (the time-reversed motion model only makes training data)
WEIGHTS_EXCLUDE = ("humor",)
# files of an action's weights folder only the evaluation reads (the Cond. VAE baseline, its anchors)
EVAL_ONLY_WEIGHTS = ("cvae.pt", "cvae.json", "MODEL_CARD_cvae.md", "anchors.npz")
ADDON_EXCLUDE = ("__pycache__",)

# Blender platform -> pip --platform tags (newest first) for the wheels we bundle.
PIP_PLATFORMS = {
    "linux-x64": ["manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64"],
    "linux-arm64": ["manylinux_2_28_aarch64", "manylinux_2_17_aarch64", "manylinux2014_aarch64"],
    "windows-x64": ["win_amd64"],
    "macos-arm64": ["macosx_11_0_arm64", "macosx_12_0_arm64", "macosx_14_0_arm64"],
    "macos-x64": ["macosx_10_9_x86_64", "macosx_10_12_x86_64", "macosx_11_0_x86_64"],
}
# What the add-on needs beyond Blender's own Python (which has numpy), pinned like
# pyproject.toml. torch must be the CPU build: on Linux that is "+cpu" from the PyTorch CPU
# index (PyPI's Linux torch is the CUDA build and needs the nvidia-* wheels); on Windows
# and macOS PyPI's torch is the CPU build.
TORCH_VERSION = "2.13.0"
# typing_extensions: torch imports it on start-up and Blender's Python does not have it (the
# wheels go in with --no-deps; torch's other dependencies, sympy, networkx, jinja2, fsspec,
# filelock, are only used by torch.compile, the hub and the like, never by the add-on).
OTHER_REQUIREMENTS = ["trimesh==5.2.5", "scipy==1.15.3", "rtree==1.4.1", "typing_extensions==4.16.0"]
TORCH_CPU_INDEX = "https://download.pytorch.org/whl/cpu"
PYTHON_VERSION = "3.11"  # Blender 4.2-4.5 ship Python 3.11


def fail(message: str) -> SystemExit:
    """A one-line error and exit status 1 (``raise fail(...)``): for what the user can fix."""
    return SystemExit(f"build.py: error: {message}")


def wheel_requirements(plat: str) -> list[str]:
    """The pinned requirements bundled for Blender platform ``plat``."""
    torch = f"torch=={TORCH_VERSION}+cpu" if plat.startswith("linux") else f"torch=={TORCH_VERSION}"
    return [torch, *OTHER_REQUIREMENTS]


def this_platform() -> str:
    import platform

    system = {"darwin": "macos"}.get(platform.system().lower(), platform.system().lower())
    machine = {"x86_64": "x64", "amd64": "x64", "aarch64": "arm64"}.get(platform.machine().lower(),
                                                                          platform.machine().lower())
    return f"{system}-{machine}"


def find_blender_ext(explicit: str | None) -> Path:
    """The ``blender_ext.py`` command-line tool: given, or found inside the bpy wheel."""
    if explicit:
        path = Path(explicit).expanduser()
        if not path.is_file():
            raise fail(f"--blender-ext {explicit}: no such file (Blender's <version>/scripts/addons_core/"
                       "bl_pkg/cli/blender_ext.py)")
        return path
    try:
        import importlib.util

        spec = importlib.util.find_spec("bpy")
    except (ImportError, ValueError):
        spec = None
    roots = []
    if spec is not None and spec.submodule_search_locations:
        roots += [Path(p) for p in spec.submodule_search_locations]
    for root in roots:
        for path in sorted(root.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py")):
            return path
    raise fail(
        f"cannot find Blender's extension tool (bl_pkg/cli/blender_ext.py) for {sys.executable}: install the "
        "bpy wheel (pip install bpy==4.5.*) or pass --blender-ext PATH (it lives in Blender's "
        "<version>/scripts/addons_core/bl_pkg/cli/).")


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
        raise fail(f"cannot rewrite the import {leftover.group(0).strip()!r}")
    return text


def stage(out: Path) -> Path:
    if out.exists():
        # Only ever wipe a folder this script staged before (or an empty one).
        earlier = (out / "blender_manifest.toml").is_file() and (out / VENDOR_NAME).is_dir()
        if not out.is_dir() or (any(out.iterdir()) and not earlier):
            raise fail(f"--stage-dir {out} exists and is not an earlier stage; name a new or empty folder")
        shutil.rmtree(out)
    shutil.copytree(REPO / "nifty_blender", out, ignore=shutil.ignore_patterns(*ADDON_EXCLUDE))
    vendored = out / VENDOR_NAME
    core_ignore = shutil.ignore_patterns(*CORE_EXCLUDE)

    def ignore(folder: str, names: list[str]) -> set[str]:
        left_out = set(core_ignore(folder, names))
        if Path(folder) == REPO / "core" / "weights":
            left_out |= set(WEIGHTS_EXCLUDE) & set(names)
        if Path(folder).parent == REPO / "core" / "weights":
            left_out |= set(EVAL_ONLY_WEIGHTS) & set(names)
        return left_out

    shutil.copytree(REPO / "core", vendored, ignore=ignore)
    for path in vendored.rglob("*.py"):
        depth = len(path.relative_to(vendored).parts) - 1
        path.write_text(rewrite_core_imports(path.read_text(encoding="utf-8"), depth), encoding="utf-8")
    shutil.copy2(REPO / "blender_manifest.toml", out / "blender_manifest.toml")
    return out


def local_wheel_dirs(wheel_dirs: list[str]) -> list[Path]:
    """The local folders wheels are taken from: ``--wheel-dir`` ones, then PIP_FIND_LINKS's."""
    dirs: list[Path] = []
    for d in wheel_dirs:
        path = Path(d).expanduser().resolve()
        if not path.is_dir():
            raise fail(f"--wheel-dir {d}: no such folder")
        dirs.append(path)
    for link in os.environ.get("PIP_FIND_LINKS", "").split():
        if link.startswith("file:"):
            link = urllib.parse.unquote(urllib.parse.urlparse(link).path)
        elif "://" in link:
            continue  # a web page of links: pip's own business
        path = Path(link).expanduser().resolve()
        if path.is_dir() and path not in dirs:
            dirs.append(path)
    return dirs


def _pip_download(req: str, plat: str, dest: Path, source: list[str], local: bool) -> tuple[Path | None, str]:
    """``pip download`` one wheel of ``req`` for ``plat`` into the empty folder ``dest``;
    returns the wheel (or None) and pip's output. ``local``: pip sees only the folders in
    ``source`` (no pip configuration files or PIP_* variables add other places)."""
    cmd = [sys.executable, "-m", "pip", "download", "--only-binary=:all:", "--no-deps",
           "--python-version", PYTHON_VERSION, "--implementation", "cp", "--dest", str(dest),
           "--disable-pip-version-check", "--progress-bar", "off"]
    for tag in PIP_PLATFORMS[plat]:
        cmd += ["--platform", tag]
    env = None
    if local:
        env = {k: v for k, v in os.environ.items() if not k.startswith("PIP_")}
        env["PIP_CONFIG_FILE"] = os.devnull
    r = subprocess.run(cmd + source + [req], capture_output=True, text=True, env=env)
    wheels = sorted(dest.glob("*.whl"))
    return (wheels[0] if r.returncode == 0 and len(wheels) == 1 else None), r.stdout + r.stderr


def fetch_wheel(req: str, plat: str, dest: Path, local_dirs: list[Path], download: bool,
                torch_index: str) -> Path:
    """One wheel of ``req`` for ``plat`` in ``dest``: from the local folders, else downloaded."""
    name = req.split("==")[0]
    tries: list[tuple[str, list[str], bool]] = []  # (where, pip's source options, local)
    if local_dirs:
        links = [a for d in local_dirs for a in ("--find-links", str(d))]
        tries.append(("local " + ", ".join(map(str, local_dirs)), ["--no-index", *links], True))
    if download:
        if name == "torch" and plat.startswith("linux"):
            tries.append((torch_index, ["--index-url", torch_index, "--retries", "1", "--timeout", "30"], False))
        else:
            tries.append(("pip's index, PyPI by default", ["--retries", "1", "--timeout", "30"], False))
    why = []
    for where, source, local in tries:
        with tempfile.TemporaryDirectory(dir=dest.parent, prefix=".pip-") as tmp:
            wheel, log = _pip_download(req, plat, Path(tmp), source, local)
            if wheel is None:
                reason = ("could not reach it" if re.search(r"NameResolution|ConnectionError|connection|timed out",
                                                            log, re.I) else "no such wheel there")
                why.append(f"{where}: {reason}")
                continue
            version = wheel.name.split("-")[1]
            if name == "torch" and "+" in version and not version.endswith("+cpu"):
                why.append(f"{where}: {wheel.name} is not the CPU build")
                continue
            target = dest / wheel.name
            if not target.exists():
                shutil.move(str(wheel), target)
            print(f"build.py: {plat}: {target.name} (from {where})", flush=True)
            return target
    looked = "; ".join(why) if why else "no local wheel folder given and --no-download set"
    hint = f" (the CPU build: {TORCH_CPU_INDEX}/torch/)" if name == "torch" and plat.startswith("linux") else ""
    raise fail(f"no wheel for {req} on {plat} (CPython {PYTHON_VERSION}) [{looked}]: download "
               f"it{hint} into a folder and pass --wheel-dir FOLDER, or build with --no-wheels")


def collect_wheels(staged: Path, platforms: list[str], wheel_dirs: list[str], download: bool,
                   torch_index: str) -> list[str]:
    dest = staged / "wheels"
    dest.mkdir(exist_ok=True)
    local_dirs = local_wheel_dirs(wheel_dirs)
    for plat in platforms:
        for req in wheel_requirements(plat):
            fetch_wheel(req, plat, dest, local_dirs, download, torch_index)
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
        sys.stdout.flush()
        sys.stderr.write(r.stderr)
        raise fail(f"blender_ext.py {args[0]} failed (exit {r.returncode}); its messages are above")
    return r.stdout


def writable_dir(path: Path, option: str) -> Path:
    """``path`` made (with its parents) and checked writable, or a one-line error naming ``option``."""
    path = path.expanduser().resolve()
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as e:
        raise fail(f"{option} {path}: cannot write there ({e.strerror or e})")
    return path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--platform", action="append", choices=sorted(PIP_PLATFORMS),
                   help=f"Blender platform to build for (repeatable; default: this machine, {this_platform()}); "
                        "several give one .zip each")
    p.add_argument("--no-wheels", action="store_true", help="bundle no wheels (the user installs torch etc.)")
    p.add_argument("--wheel-dir", action="append", default=[], metavar="FOLDER",
                   help="take wheels from this local folder first (repeatable; the folders in PIP_FIND_LINKS "
                        "are used too)")
    p.add_argument("--no-download", action="store_true",
                   help="use only the local wheel folders: fail if a wheel is not there")
    p.add_argument("--torch-index", default=TORCH_CPU_INDEX, metavar="URL",
                   help=f"PyPI-compatible index for Linux's torch CPU build when it is not in a local folder "
                        f"(default: {TORCH_CPU_INDEX})")
    p.add_argument("--output-dir", default=str(REPO / "dist"), help="where the .zip files go (default: dist/)")
    p.add_argument("--stage-dir", default=str(REPO / "dist" / "stage"), help="staging folder (default: dist/stage)")
    p.add_argument("--blender-ext", help="path to Blender's bl_pkg/cli/blender_ext.py (default: from the bpy wheel)")
    args = p.parse_args(argv)

    platforms = list(dict.fromkeys(args.platform or [this_platform()]))
    if not args.no_wheels and platforms[0] not in PIP_PLATFORMS:
        raise fail(f"no wheels known for this machine's platform {platforms[0]}: pass --platform "
                   f"({', '.join(PIP_PLATFORMS)}) or --no-wheels")
    tool = find_blender_ext(args.blender_ext)
    out = Path(args.output_dir).expanduser().resolve()
    staged = Path(args.stage_dir).expanduser().resolve()
    if staged == out or staged in out.parents:
        raise fail(f"--output-dir {out} must not be inside --stage-dir {staged} (the stage is wiped and zipped)")
    if staged == REPO or staged in REPO.parents or any(
            staged == REPO / d or (REPO / d) in staged.parents for d in ("core", "nifty_blender")):
        raise fail(f"--stage-dir {staged} must not be the repository, above it, or inside core/ or nifty_blender/")
    out = writable_dir(out, "--output-dir")
    staged = stage(writable_dir(staged, "--stage-dir"))
    wheels = [] if args.no_wheels else collect_wheels(staged, platforms, args.wheel_dir, not args.no_download,
                                                      args.torch_index)
    manifest = tomllib.loads((REPO / "blender_manifest.toml").read_text(encoding="utf-8"))
    write_manifest(staged, wheels, platforms if (wheels or args.platform) else manifest.get("platforms", platforms))

    # blender_ext.py build takes --output-dir or --output-filepath, never both; --split-platforms
    # names each .zip {id}-{version}-{platform}.zip inside --output-dir.
    name = f"{manifest['id']}-{manifest['version']}"
    build_args = ["build", "--source-dir", str(staged)]
    if not wheels:
        build_args += ["--output-dir", str(out)]
        expected = [out / f"{name}.zip"]
    elif len(platforms) > 1:
        build_args += ["--output-dir", str(out), "--split-platforms"]
        expected = [out / f"{name}-{plat.replace('-', '_')}.zip" for plat in platforms]
    else:
        expected = [out / f"{name}-{platforms[0].replace('-', '_')}.zip"]
        build_args += ["--output-filepath", str(expected[0])]
    for z in expected:
        z.unlink(missing_ok=True)  # no stale .zip passes for a new one
    print(f"build.py: zipping {len(expected)} package(s)", flush=True)
    run_tool(tool, *build_args)
    for z in expected:
        if not z.is_file():
            raise fail(f"blender_ext.py build made no {z}")
        run_tool(tool, "validate", str(z))
    for z in expected:
        size = z.stat().st_size
        print(f"build.py: built and validated {z} ({size / 1e6:.1f} MB, {size} bytes)", flush=True)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except OSError as e:  # a full disk, a folder that vanished: a message, not a traceback
        sys.exit(f"build.py: error: {e}")
