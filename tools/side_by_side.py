"""
Two PNGs of one height side by side in one PNG (``make demo``: the spheres on the left, the
Gaussian surface on the right).

    python tools/side_by_side.py LEFT.png RIGHT.png -o OUT.png
"""

import argparse
import sys
from pathlib import Path

import numpy as np
from PIL import Image


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("left", type=Path)
    parser.add_argument("right", type=Path)
    parser.add_argument("-o", "--output", type=Path, required=True)
    args = parser.parse_args()
    halves = [np.asarray(Image.open(path).convert("RGBA")) for path in (args.left, args.right)]
    if halves[0].shape[0] != halves[1].shape[0]:
        print(f"side_by_side: error: {args.right}: {halves[1].shape[0]} rows, not "
              f"{halves[0].shape[0]} as {args.left}", file=sys.stderr)
        return 2
    Image.fromarray(np.concatenate(halves, axis=1)).save(args.output)
    return 0


if __name__ == "__main__":
    sys.exit(main())
