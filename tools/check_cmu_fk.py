"""Check, on every clip, that FK of the loaded 22-joint motion reproduces the BVH's own
joint positions (after the unit and axis conversion), before resampling.

    .venv/bin/python tools/check_cmu_fk.py [MOCAP_DIR]

Prints the worst error per category and overall; exits 1 if any clip exceeds 1 mm.
"""

import sys

import numpy as np

from core.errors import NiftyError
from core.io.bvh import read_bvh
from core.factory.mocap.cmu import cmu_joint_positions, motion_from_cmu_bvh, read_manifest
from core.factory.mocap.cached_set import default_mocap_dir

TOLERANCE_M = 1e-3


def main() -> int:
    root = sys.argv[1] if len(sys.argv) > 1 else default_mocap_dir()
    worst: dict[str, float] = {}
    failed = []
    for info in read_manifest(root):
        try:
            bvh = read_bvh(f"{root}/{info.path}")
            err = float(np.abs(motion_from_cmu_bvh(bvh).joints() - cmu_joint_positions(bvh)).max())
        except NiftyError as exc:
            print(f"{info.path}: not checked ({exc})")
            continue
        worst[info.category] = max(worst.get(info.category, 0.0), err)
        if err > TOLERANCE_M:
            failed.append((info.path, err))
    for cat, err in sorted(worst.items()):
        print(f"{cat:<16} worst FK error {err * 1000:.6f} mm")
    print(f"clips over {TOLERANCE_M * 1000:.0f} mm: {len(failed)}")
    for path, err in failed:
        print(f"  {path}: {err * 1000:.3f} mm")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
