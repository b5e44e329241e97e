"""Convert the SnowVision sherd layout (xyz + curve PNG) into labelled PLY files.

The layout (see ``shared/data/real/snowvision-sherds-train/SOURCE.md``): ``xyz/<id>.xyz.gz``
(ASCII "x y z", mm) and ``curve/<id>.png`` (0/255: the design's curve structures). The PNG
is registered to the points with 0.1 mm pixels, column ``j = floor((x - min x) / 0.1)``,
row ``i = H - 1 - floor((y - min y) / 0.1)`` (row 0 at the largest y), clipped to the
image. A point's label is 1 where its pixel of the curve map is set, else 0.

Usage::

    python tools/sherds_to_ply.py SHERDS_DIR OUTDIR [--ids ID ...] [--overwrite]

writes ``OUTDIR/<id>.ply`` (binary PLY with a ``label`` property and ``comment units mm``),
a data set folder for ``microtopo train`` / ``evaluate``. The files are never copied into
the project: name a scratch folder (``/tmp/sherds``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

#: Pixel size of the sherds' PNG maps, mm.
PIXEL_MM = 0.1


def curve_labels(xyz: NDArray[np.float64], curve: NDArray[np.uint8]) -> NDArray[np.int32]:
    """Per-point labels (0/1) of ``xyz`` from the curve map, registered as SOURCE.md says.

    >>> xyz = np.array([[0.0, 0.0, 0.0], [0.25, 0.15, 0.0]])
    >>> curve = np.zeros((2, 3), np.uint8); curve[1, 0] = 255   # row 1 = the smallest y
    >>> curve_labels(xyz, curve).tolist()
    [1, 0]
    """
    img = curve if curve.ndim == 2 else curve[..., 0]
    h, w = img.shape
    x, y = xyz[:, 0], xyz[:, 1]
    j = np.clip(np.floor((x - x.min()) / PIXEL_MM).astype(np.int64), 0, w - 1)
    i = np.clip(h - 1 - np.floor((y - y.min()) / PIXEL_MM).astype(np.int64), 0, h - 1)
    return (img[i, j] > 127).astype(np.int32)


def convert(root: Path, sherd: str, out: Path, *, overwrite: bool = False) -> Path:
    """Write ``out/<sherd>.ply`` from ``root/xyz/<sherd>.xyz.gz`` and its curve PNG."""
    from PIL import Image

    import microtopo
    from microtopo.types import PointCloud

    cloud = microtopo.read_points(root / "xyz" / f"{sherd}.xyz.gz")
    curve = np.asarray(Image.open(root / "curve" / f"{sherd}.png"))
    labels = curve_labels(cloud.xyz, curve)
    labelled = PointCloud(cloud.xyz, labels=labels, units="mm")
    return microtopo.io.write_points(out / f"{sherd}.ply", labelled, overwrite=overwrite)


def sherd_ids(root: Path) -> list[str]:
    """The sherds of ``root`` that have both a point cloud and a curve map, sorted."""
    ids = [p.name.removesuffix(".xyz.gz") for p in (root / "xyz").glob("*.xyz.gz")]
    return sorted(i for i in ids if (root / "curve" / f"{i}.png").is_file())


def convert_all(
    root: Path, out: Path, ids: list[str] | None = None, *, overwrite: bool = False
) -> list[Path]:
    """Convert the sherds ``ids`` (default: all) of ``root`` into ``out``; existing files
    are kept unless ``overwrite`` (so a cache folder is converted once)."""
    out.mkdir(parents=True, exist_ok=True)
    done = []
    for sherd in ids or sherd_ids(root):
        target = out / f"{sherd}.ply"
        if target.is_file() and not overwrite:
            done.append(target)
            continue
        done.append(convert(root, sherd, out, overwrite=overwrite))
    return done


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sherds", type=Path, help="folder with xyz/ and curve/")
    parser.add_argument("output", type=Path, help="folder for the labelled PLY files")
    parser.add_argument("--ids", nargs="+", help="only these sherds (default: all)")
    parser.add_argument("--overwrite", action="store_true", help="replace existing PLY files")
    args = parser.parse_args(argv)
    if not (args.sherds / "xyz").is_dir():
        print(f"error: {args.sherds} has no xyz/ folder", file=sys.stderr)
        return 2
    paths = convert_all(args.sherds, args.output, args.ids, overwrite=args.overwrite)
    print(f"{len(paths)} labelled sherds in {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
