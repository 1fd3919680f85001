"""Benchmark: convert the whole CMU set cold, then load it from the cache.

    .venv/bin/python tools/bench_mocap.py [MOCAP_DIR]

Prints wall time and peak resident memory of each, measured in fresh subprocesses.
"""

import subprocess
import sys
import tempfile

CODE = """
import resource, sys, time
from core.factory.mocap.cached_set import load_mocap_dataset
t = time.perf_counter()
d = load_mocap_dataset({mocap!r}, {cache!r})
dt = time.perf_counter() - t
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(f"{{len(d.clips)}} clips, {{d.total_minutes:.1f}} min: {{dt:.2f}} s, peak RSS {{peak:.0f}} MB")
"""


def main() -> None:
    mocap = sys.argv[1] if len(sys.argv) > 1 else None
    with tempfile.TemporaryDirectory() as cache:
        for label in ("cold (convert + write cache)", "cached"):
            out = subprocess.run([sys.executable, "-c", CODE.format(mocap=mocap, cache=cache)], capture_output=True, text=True, check=True)
            print(f"{label:<30} {out.stdout.strip()}")


if __name__ == "__main__":
    main()
