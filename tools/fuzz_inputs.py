"""Fuzz the readers of user files (issue 17; a developer tool, not run in CI).

    .venv/bin/python tools/fuzz_inputs.py [--count 100000] [--targets bvh,mesh,npz,settings] [--seed 0]
                                          [--max-rss-mb 3000] [--keep DIR]

Each target reads mutations of valid files (plain seeded mutation: byte flips, inserted and
deleted runs, tokens and numbers spliced in, whole lines duplicated or dropped, and for
the structured formats changed arrays / JSON values), and asserts that nothing but the
project's own errors (``core.errors.NiftyError``) escapes and that the peak memory stays
under ``--max-rss-mb``:

* ``bvh``:      ``core.io.bvh.parse_bvh``, then the CMU mapping (``motion_from_cmu_bvh``) of what parses
* ``mesh``:     ``core.geometry.mesh_file.load_mesh_file`` on .obj / .ply / .stl / .off / .glb files,
                then the generation path's ``check_mesh`` on what loads
* ``npz``:      ``core.motion.motion.load_motion_npz`` (bytes mutated, and arrays changed in shape,
                dtype and value)
* ``settings``: ``core.generate.settings.GenerationSettings.read`` of a ``defaults.json``

It prints, per target: inputs, how many were read, how many refused with a project
error, distinct error messages (numbers masked), any other exception (a bug: its type,
message and the input written to ``--keep``), peak RSS and time. Exit 1 when a bug or the
memory bound was hit.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import re
import resource
import sys
import tempfile
import time
import traceback
import warnings
import zipfile
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from core.errors import NiftyError  # noqa: E402

TOKENS_BVH = [b"{", b"}", b"ROOT", b"JOINT", b"End Site", b"OFFSET", b"CHANNELS", b"MOTION", b"HIERARCHY",
              b"Frames:", b"Frame Time:", b"Xposition", b"Zrotation", b"Wrotation", b"nan", b"inf", b"-inf",
              b"1e308", b"-1e308", b"1e-320", b"0", b"-1", b"999999999", b"\n", b"\t", b"\x00", b"\xff\xfe", b"\r\n"]
TOKENS_MESH = [b"v ", b"f ", b"vn ", b"vt ", b"o ", b"g ", b"usemtl ", b"mtllib x.mtl\n", b"nan", b"inf", b"-1",
               b"0", b"1e308", b"999999999", b"/", b"//", b"\n", b"element vertex ", b"element face ", b"end_header\n",
               b"property float x\n", b"solid ", b"facet normal ", b"endloop", b"OFF\n", b"glTF", b"JSON", b"BIN\x00",
               b'"accessors"', b'"bufferViews"', b'"count":', b"4294967295", b"\x00", b"\xff"]
NUMBERS = [b"0", b"-0", b"1", b"-1", b"nan", b"NaN", b"inf", b"-inf", b"1e308", b"-1e308", b"1e-320", b"2147483648",
           b"18446744073709551616", b"0.5", b"3", b"100000000", b"", b"x"]


# --------------------------------------------------------------------------------------
# Mutations


def mutate_bytes(data: bytes, rng: np.random.Generator, tokens: list[bytes]) -> bytes:
    """1-4 random edits of ``data``."""
    buf = bytearray(data)
    for _ in range(int(rng.integers(1, 5))):
        kind = int(rng.integers(0, 9))
        n = len(buf)
        at = int(rng.integers(0, n + 1)) if n else 0
        if kind == 0 and n:                                   # flip a byte
            buf[min(at, n - 1)] = int(rng.integers(0, 256))
        elif kind == 1 and n:                                 # delete a run
            del buf[at:at + int(rng.integers(1, 64))]
        elif kind == 2:                                       # insert a token
            buf[at:at] = tokens[int(rng.integers(0, len(tokens)))]
        elif kind == 3:                                       # replace a number by a strange one
            spans = [m.span() for m in re.finditer(rb"-?\d+(\.\d+)?(e-?\d+)?", bytes(buf[:200_000]))]
            if spans:
                a, b = spans[int(rng.integers(0, len(spans)))]
                buf[a:b] = NUMBERS[int(rng.integers(0, len(NUMBERS)))]
        elif kind == 4 and n:                                 # duplicate a line
            lines = bytes(buf).split(b"\n")
            i = int(rng.integers(0, len(lines)))
            lines.insert(i, lines[i])
            buf = bytearray(b"\n".join(lines))
        elif kind == 5 and n:                                 # drop a line
            lines = bytes(buf).split(b"\n")
            del lines[int(rng.integers(0, len(lines)))]
            buf = bytearray(b"\n".join(lines))
        elif kind == 6 and n:                                 # truncate
            del buf[at:]
        elif kind == 7 and n:                                 # swap two runs
            b0, b1 = sorted(int(x) for x in rng.integers(0, n, 2))
            buf[b0:b1] = bytes(reversed(buf[b0:b1]))
        else:                                                 # random bytes
            buf[at:at] = rng.integers(0, 256, int(rng.integers(1, 16)), dtype=np.uint8).tobytes()
    return bytes(buf)


# --------------------------------------------------------------------------------------
# Seeds: small valid files


def bvh_seeds() -> list[bytes]:
    import importlib.util

    spec = importlib.util.spec_from_file_location("bvh_fuzz", REPO / "tests" / "runtime" / "test_bvh_fuzz.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # SMALL and a 3-frame CMU excerpt (when ../shared is there)
    return [b.encode() for b in mod.BASES]


def mesh_seeds() -> list[tuple[str, bytes]]:
    import trimesh

    from core.objects.library import make_object

    out = []
    for kind in ("stool_low_round", "box"):
        o = make_object(kind, 0)
        mesh = trimesh.Trimesh(np.asarray(o.vertices), np.asarray(o.faces), process=False)
        for suffix in ("obj", "ply", "stl", "off", "glb"):
            data = mesh.export(file_type=suffix)
            out.append((suffix, data.encode() if isinstance(data, str) else bytes(data)))
        out.append(("ply", mesh.export(file_type="ply", encoding="ascii")))
    return out


def npz_seed() -> dict[str, np.ndarray]:
    from core.motion.motion import Motion, save_motion_npz
    from core.rotations import quat_from_axis_angle
    from core.skeleton import NUM_JOINTS, Skeleton

    g = np.random.default_rng(0)
    aa = 0.2 * g.normal(size=(12, NUM_JOINTS, 3))
    trans = np.cumsum(0.02 * g.normal(size=(12, 3)), 0) + [0.0, 0.0, 0.9]
    with tempfile.TemporaryDirectory() as tmp:
        save_motion_npz(Path(tmp) / "m.npz", Motion(quat_from_axis_angle(aa), trans, Skeleton.template(), 30.0))
        with np.load(Path(tmp) / "m.npz") as d:
            return {k: d[k] for k in d.files}


def mutate_arrays(arrays: dict[str, np.ndarray], rng: np.random.Generator) -> dict[str, np.ndarray]:
    out = dict(arrays)
    for _ in range(int(rng.integers(1, 4))):
        key = list(out)[int(rng.integers(0, len(out)))] if out else "rotations"
        a = out.get(key, np.zeros(3))
        kind = int(rng.integers(0, 10))
        if kind == 0:
            out.pop(key, None)
        elif kind == 1 and a.size:                          # a value made strange
            b = np.array(a, dtype=np.float64 if a.dtype.kind in "fiu" else a.dtype).copy()
            if b.dtype.kind == "f":
                b.flat[int(rng.integers(0, b.size))] = [np.nan, np.inf, -np.inf, 1e300, 0.0, -1e-320][int(rng.integers(0, 6))]
            out[key] = b
        elif kind == 2 and a.ndim:                          # fewer or more rows
            out[key] = a[: int(rng.integers(0, max(1, a.shape[0]) + 1))] if rng.random() < 0.5 \
                else np.concatenate([a] * int(rng.integers(2, 4)))
        elif kind == 3:                                     # another shape
            out[key] = np.zeros(tuple(int(x) for x in rng.integers(0, 5, int(rng.integers(0, 4)))), dtype=np.float32)
        elif kind == 4:                                     # another dtype
            try:
                out[key] = np.asarray(a).astype([np.int8, np.float16, np.complex64, np.bool_, "U3"][int(rng.integers(0, 5))])
            except (TypeError, ValueError):  # text that is no number
                out[key] = np.asarray(a).astype("U3")
        elif kind == 5:                                     # a scalar where an array was, or text
            out[key] = np.array(["nonsense"]) if rng.random() < 0.5 else np.float64(rng.normal())
        elif kind == 6 and a.size and a.dtype.kind == "f":  # scaled (units)
            out[key] = a * [100.0, 0.001, 1e6, -1.0][int(rng.integers(0, 4))]
        elif kind == 7:
            out["fps"] = np.array([0, -30, 1e9, np.nan, 24, 1001][int(rng.integers(0, 6))], dtype=np.float64)
        elif kind == 8:
            out["joint_names"] = np.array(["pelvis"] * int(rng.integers(0, 30)))
        else:                                               # an extra array
            out[f"extra{int(rng.integers(0, 3))}"] = rng.normal(size=int(rng.integers(0, 10)))
    return out


def settings_seed() -> str:
    return (REPO / "core" / "weights" / "sit" / "defaults.json").read_text() \
        if (REPO / "core" / "weights" / "sit" / "defaults.json").is_file() else json.dumps({"steps": 10, "guidance": 1.0})


JSON_VALUES = [None, True, False, 0, -1, 1e308, "10", "nan", [], {}, [1, 2], 2**70, -0.0, "", "x0", 0.5]


def mutate_json(text: str, rng: np.random.Generator) -> bytes:
    if rng.random() < 0.4:
        return mutate_bytes(text.encode(), rng, [b"{", b"}", b":", b",", b'"', b"NaN", b"Infinity", b"-Infinity",
                                                 b"null", b"1e999", b"\\u0000", b"[", b"]"])
    try:
        values = json.loads(text)
    except ValueError:
        values = {}
    if not isinstance(values, dict):
        values = {}
    for _ in range(int(rng.integers(1, 4))):
        kind = int(rng.integers(0, 4))
        keys = list(values)
        if kind == 0 and keys:
            values[keys[int(rng.integers(0, len(keys)))]] = JSON_VALUES[int(rng.integers(0, len(JSON_VALUES)))]
        elif kind == 1 and keys:
            values.pop(keys[int(rng.integers(0, len(keys)))])
        elif kind == 2:
            values[["steps", "guidance", "cfg", "gradient", "ancestral", "bogus", "settle_seat"][int(rng.integers(0, 7))]] = \
                JSON_VALUES[int(rng.integers(0, len(JSON_VALUES)))]
        else:
            values = [values] if rng.random() < 0.5 else JSON_VALUES[int(rng.integers(0, len(JSON_VALUES)))]
            break
    return json.dumps(values, allow_nan=True).encode()


# --------------------------------------------------------------------------------------
# Targets: each reads one input, returns True when it was read (False: refused)


def run_bvh(data: bytes, tmp: Path) -> None:
    from core.factory.mocap.cmu import motion_from_cmu_bvh
    from core.io.bvh import parse_bvh

    bvh = parse_bvh(data)
    if any(j.name == "hip" for j in bvh.joints):  # a CMU hierarchy: its mapping too
        motion_from_cmu_bvh(bvh)


def run_mesh(item: tuple[str, bytes], tmp: Path) -> None:
    from core.generate import check_mesh
    from core.geometry.mesh_file import load_mesh_file

    suffix, data = item
    path = tmp / f"m.{suffix}"
    path.write_bytes(data)
    v, f = load_mesh_file(path)
    check_mesh(v, f)


def run_npz(item, tmp: Path) -> None:
    from core.motion.motion import load_motion_npz

    path = tmp / "m.npz"
    if isinstance(item, bytes):
        path.write_bytes(item)
    else:
        np.savez(path, **item)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        load_motion_npz(path)


def run_settings(data: bytes, tmp: Path) -> None:
    from core.generate.settings import GenerationSettings

    (tmp / "defaults.json").write_bytes(data)
    GenerationSettings.read(tmp)


def npz_bytes(arrays) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def make_inputs(target: str, rng: np.random.Generator):
    """An endless stream of mutated inputs for ``target``."""
    if target == "bvh":
        seeds = bvh_seeds()
        while True:
            yield mutate_bytes(seeds[int(rng.integers(0, len(seeds)))], rng, TOKENS_BVH)
    if target == "mesh":
        seeds = mesh_seeds()
        while True:
            suffix, data = seeds[int(rng.integers(0, len(seeds)))]
            if rng.random() < 0.1:  # the same bytes under another name
                suffix = ["obj", "ply", "stl", "off", "glb", "gltf"][int(rng.integers(0, 6))]
            yield suffix, mutate_bytes(data, rng, TOKENS_MESH)
    if target == "npz":
        seed = npz_seed()
        raw = npz_bytes(seed)
        while True:
            r = rng.random()
            if r < 0.3:
                yield mutate_bytes(raw, rng, [b"PK\x03\x04", b"\x93NUMPY", b"\x00" * 8, b"\xff" * 8])
            elif r < 0.4:  # a valid archive, a member's bytes mutated (the .npy header and data)
                with zipfile.ZipFile(io.BytesIO(raw)) as z:
                    members = {n: z.read(n) for n in z.namelist()}
                name = list(members)[int(rng.integers(0, len(members)))]
                members[name] = mutate_bytes(members[name], rng, [b"{", b"'shape': (", b"'descr': '<f8'", b"True"])
                buf = io.BytesIO()
                with zipfile.ZipFile(buf, "w") as z:
                    for n, b in members.items():
                        z.writestr(n, b)
                yield buf.getvalue()
            else:
                yield mutate_arrays(seed, rng)
    if target == "settings":
        seed = settings_seed()
        while True:
            yield mutate_json(seed, rng)
    raise ValueError(target)


RUNNERS = {"bvh": run_bvh, "mesh": run_mesh, "npz": run_npz, "settings": run_settings}


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def masked(message: str) -> str:
    message = re.sub(r"'[^']*'|\"[^\"]*\"", "'…'", message)
    return re.sub(r"-?\d+(\.\d+)?(e[-+]?\d+)?", "N", message)[:140]


def fuzz(target: str, count: int, seed: int, keep: Path | None, max_rss_mb: float) -> dict:
    rng = np.random.default_rng([seed, list(RUNNERS).index(target)])
    run = RUNNERS[target]
    read = refused = 0
    messages: dict[str, int] = {}
    bugs: list[dict] = []
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(dir="/dev/shm" if os.path.isdir("/dev/shm") else None) as tmp:
        tmp = Path(tmp)
        inputs = make_inputs(target, rng)
        for i in range(count):
            item = next(inputs)
            try:
                run(item, tmp)
                read += 1
            except NiftyError as exc:
                refused += 1
                key = f"{type(exc).__name__}: {masked(str(exc))}"
                messages[key] = messages.get(key, 0) + 1
            except Exception as exc:  # noqa: BLE001 - what the fuzzer looks for
                bug = {"input": i, "type": type(exc).__name__, "message": str(exc)[:300],
                       "where": traceback.extract_tb(exc.__traceback__)[-1].filename.replace(str(REPO) + "/", "")
                       + f":{traceback.extract_tb(exc.__traceback__)[-1].lineno}"}
                bugs.append(bug)
                if keep is not None:
                    keep.mkdir(parents=True, exist_ok=True)
                    data = item if isinstance(item, bytes) else (item[1] if isinstance(item, tuple) else npz_bytes(item))
                    name = f"{target}_{i}" + (f".{item[0]}" if isinstance(item, tuple) else "")
                    (keep / name).write_bytes(data)
            if peak_rss_mb() > max_rss_mb:
                bugs.append({"input": i, "type": "MemoryBound", "message": f"peak RSS {peak_rss_mb():.0f} MB"})
                break
            if (i + 1) % max(1, count // 10) == 0:
                print(f"  {target}: {i + 1}/{count} ({time.perf_counter() - t0:.0f} s, {len(bugs)} bugs)",
                      file=sys.stderr, flush=True)
    return {"target": target, "inputs": i + 1, "read": read, "refused": refused, "distinct_messages": len(messages),
            "top_messages": sorted(messages.items(), key=lambda kv: -kv[1])[:8], "bugs": bugs,
            "peak_rss_mb": round(peak_rss_mb(), 1), "seconds": round(time.perf_counter() - t0, 1)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--count", type=int, default=100_000, help="inputs per target")
    p.add_argument("--targets", default="bvh,mesh,npz,settings")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-rss-mb", type=float, default=3000.0)
    p.add_argument("--keep", type=Path, default=None, help="write the inputs that raised a non-project error here")
    p.add_argument("--json", type=Path, default=None, help="also write the figures as JSON")
    args = p.parse_args(argv)
    warnings.simplefilter("ignore")  # numpy/trimesh warnings on garbage are not failures
    results = []
    for target in args.targets.split(","):
        r = fuzz(target, args.count, args.seed, args.keep, args.max_rss_mb)
        results.append(r)
        kinds = {}
        for b in r["bugs"]:
            kinds.setdefault((b["type"], b.get("where", "")), []).append(b)
        print(f"{target}: {r['inputs']} inputs, {r['read']} read, {r['refused']} refused with a project error "
              f"({r['distinct_messages']} distinct messages), {len(r['bugs'])} other exceptions, "
              f"peak RSS {r['peak_rss_mb']:.0f} MB, {r['seconds']:.0f} s", flush=True)
        for msg, n in r["top_messages"]:
            print(f"    {n:7d}  {msg}")
        for (kind, where), group in kinds.items():
            print(f"    BUG {len(group)}x {kind} at {where}: {group[0]['message'][:200]} (input {group[0]['input']})")
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=1, default=str))
    return 1 if any(r["bugs"] for r in results) else 0


if __name__ == "__main__":
    sys.exit(main())
