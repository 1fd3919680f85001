"""The picture of the object library (docs/objects.png).

    python tools/render_objects.py [docs/objects.png] [--seed 0]
"""

from __future__ import annotations

import argparse

from core.factory.pictures.library_sheet import render_library, write_png


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("output", nargs="?", default="docs/objects.png")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    write_png(args.output, render_library(args.seed))
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
