"""``python -m core mocap``: load the CMU set and report; ``--convert`` one BVH file;
``--approach-durations`` the median interaction durations behind N_A."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("mocap", help="load the motion capture set and print what was loaded, or convert one BVH")
    p.add_argument("--mocap-dir", type=Path, default=None, help="folder of CMU BVH files (default: ../shared/mocap/cmu)")
    p.add_argument("--cache-dir", type=Path, default=None, help="where the converted set is cached (default: ~/.cache/nifty)")
    p.add_argument("--convert", type=Path, metavar="IN.bvh", help="convert one CMU-style BVH file to the motion .npz format")
    p.add_argument("--out", type=Path, metavar="OUT.npz", help="output file for --convert")
    p.add_argument("--approach-durations", action="store_true",
                   help="measure the median sit/lift interaction duration, the N_A of the penetration metric")
    p.set_defaults(handler=_run, usage_error=p.error)


def _run(args: argparse.Namespace) -> int:
    if args.convert is not None:
        if args.out is None:
            args.usage_error("--convert needs --out OUT.npz")
        out = args.out.resolve()
        if out == args.convert.resolve():
            args.usage_error(f"--out {args.out} is the input BVH: writing there would overwrite it; name another file")
        if args.out.is_dir():
            args.usage_error(f"--out {args.out} is a folder: name a file")
        if not out.parent.is_dir():
            args.usage_error(f"--out {args.out}: the folder {out.parent} does not exist")
        return convert_one(args.convert, args.out)
    if args.approach_durations:
        from core.factory.mocap.cached_set import load_mocap_dataset
        from core.factory.metrics.approach import print_approach_durations

        print_approach_durations(load_mocap_dataset(args.mocap_dir, args.cache_dir))
        return 0
    return report(args.mocap_dir, args.cache_dir)


def convert_one(source: Path, out: Path) -> int:
    from core.factory.mocap.convert import convert_bvh_file

    clip = convert_bvh_file(source, out)
    motion = clip.motion
    height = float(motion.skeleton.rest_positions()[:, 2].ptp())
    print(f"wrote {out}: {motion.num_frames} frames at {motion.fps:g} fps ({motion.duration:.1f} s); "
          f"read as {clip.units} (the skeleton stands {height:.2f} m from toes to head)")
    return 0


def report(mocap_dir: Path | None, cache_dir: Path | None) -> int:
    from core.factory.mocap.cached_set import load_mocap_dataset

    start = time.perf_counter()

    def progress(done: int, total: int, clip: str) -> None:
        if done % 25 == 0 or done == total:
            print(f"  converted {done}/{total} clips", file=sys.stderr)

    dataset = load_mocap_dataset(mocap_dir, cache_dir, progress=progress)
    elapsed = time.perf_counter() - start
    counts, minutes = dataset.clips_per_category(), dataset.minutes_per_category()
    print(f"{'category':<16}{'clips':>6}{'minutes':>9}")
    for cat in counts:
        print(f"{cat:<16}{counts[cat]:>6}{minutes[cat]:>9.1f}")
    print(f"{'total':<16}{len(dataset.clips):>6}{dataset.total_minutes:>9.1f}")
    print(f"rejected: {len(dataset.rejected)}")
    for r in dataset.rejected:
        print(f"  {r.info.path}: {r.reason}")
    print(f"({elapsed:.1f} s)")
    return 0
