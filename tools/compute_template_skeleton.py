"""Print the template skeleton (core/skeleton.py: _TEMPLATE_OFFSETS_M): the mean rest
offsets over the CMU subjects, made left-right symmetric.

    .venv/bin/python tools/compute_template_skeleton.py [MOCAP_DIR]
"""

import sys

import numpy as np

from core.factory.mocap.cached_set import load_mocap_dataset
from core.skeleton import JOINT_NAMES, MIRROR_INDEX


def main() -> None:
    dataset = load_mocap_dataset(sys.argv[1] if len(sys.argv) > 1 else None)
    per_subject = {}
    for clip in dataset.clips:
        per_subject.setdefault(clip.info.subject, clip.motion.skeleton.offsets)
    mean = np.mean(list(per_subject.values()), axis=0)
    symmetric = 0.5 * (mean + mean[list(MIRROR_INDEX)] * np.array([-1.0, 1.0, 1.0]))
    print(f"# mean over {len(per_subject)} subjects, symmetrised")
    for name, row in zip(JOINT_NAMES, symmetric):
        print(f"        [{row[0]:.4f}, {row[1]:.4f}, {row[2]:.4f}],  # {name}")


if __name__ == "__main__":
    main()
