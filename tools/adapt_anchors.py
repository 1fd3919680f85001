"""Make the adapted sit (or lift) anchors of issue 16 and write them, with the CMU
anchors, as one anchor file for ``python -m core data --anchors FILE.json``; optionally
the picture sheet.

    python tools/adapt_anchors.py --out anchors_sit.json [--action sit|lift] [--count 96] [--seed 0]
                                  [--sheet docs/adapted_anchors.png] [--report OUT.json]
                                  [--mocap-dir DIR] [--no-cmu] [--raised]

``--raised`` (lift): boxes standing on a table (``RAISED_LIFT_TARGETS``) instead of the
floor kinds.

Prints the adapted anchors per kind and every refusal reason (how many).
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--action", choices=("sit", "lift"), default="sit")
    p.add_argument("--count", type=int, default=96)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--sheet", type=Path, default=None)
    p.add_argument("--report", type=Path, default=None)
    p.add_argument("--mocap-dir", type=Path, default=None)
    p.add_argument("--no-cmu", action="store_true", help="write the adapted anchors only")
    p.add_argument("--raised", action="store_true", help="lift: boxes on a table instead of the floor kinds")
    args = p.parse_args(argv)

    from core.commands.data import load_anchors
    from core.factory.anchors.adapt import adapt_sit_anchors
    from core.factory.anchors.adapt_lift import RAISED_LIFT_TARGETS, adapt_lift_anchors
    from core.factory.anchors.anchor import save_anchor_file

    cmu = load_anchors(args.action, None, args.mocap_dir)
    if args.raised and args.action != "lift":
        p.error("--raised is for --action lift")
    if args.raised:
        done, refused = adapt_lift_anchors(cmu, args.count, args.seed, targets=RAISED_LIFT_TARGETS)
    else:
        adapt = adapt_sit_anchors if args.action == "sit" else adapt_lift_anchors
        done, refused = adapt(cmu, args.count, args.seed)
    anchors = ([] if args.no_cmu else list(cmu)) + [a.anchor for a in done]
    save_anchor_file(args.out, anchors)
    kinds = collections.Counter((a.anchor.object.kind, a.feet) for a in done)
    print(f"{args.out}: {0 if args.no_cmu else len(cmu)} CMU + {len(done)} adapted {args.action} anchors "
          f"(from {len(cmu)} CMU anchors; {len(refused)} tries refused)")
    for (kind, feet), n in sorted(kinds.items()):
        print(f"  {kind:10s} {'feet' if args.action == 'sit' else 'grip'} {feet:9s} {n}")
    import re

    reasons = collections.Counter((r.kind, re.sub(r"-?[0-9.]+ cm ?", "", r.reason.split(" (")[0]).strip())
                                  for r in refused)
    for (kind, reason), n in sorted(reasons.items()):
        print(f"  refused {kind:10s} {n:3d}  {reason}")
    if args.report:
        args.report.write_text(json.dumps({"adapted": [{"name": a.anchor.name, "source": a.source, "kind": a.anchor.object.kind,
                                                        "feet": a.feet, **a.checks} for a in done],
                                           "refused": [r.__dict__ for r in refused]}, indent=1))
    if args.sheet:
        from core.factory.anchors.sheet import anchor_sheet
        from core.factory.pictures.library_sheet import write_png

        write_png(args.sheet, anchor_sheet(done))
        print(f"wrote {args.sheet}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
