"""A contact sheet of recorded demonstrations (``caster demos record``): per demonstration one
row per camera, six frames evenly spread over the demonstration, each 160x120 and labelled
with the goal, the camera and the time; written as a JPEG (quality 80).

    .venv/bin/python plugins/caster-tasks/scripts/render_demo_sheet.py OUT.jpg DEMO_DIR [DEMO_DIR ...]

e.g. ``docs/images/cabinet_demos.jpg`` from ``caster demos record cabinet --seeds 0 --out
runs/demos/cabinet`` and ``caster demos record cabinet --variant gc --seeds 1 --out
runs/demos/cabinet_gc``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

from caster_core.demos import load_demo

COLUMNS = 6
TILE = (160, 120)


def sheet(folders: list[Path]) -> np.ndarray:
    """The sheet ``uint8 (H, W, 3)`` RGB of the demonstrations in ``folders``."""
    rows = []
    for folder in folders:
        demo = load_demo(folder)
        for camera in demo.cameras:
            picks = np.linspace(0, len(camera.frame_indices) - 1, COLUMNS).round().astype(int)
            tiles = []
            for k, pick in enumerate(picks):
                tile = cv2.resize(camera.rgb[pick], TILE, interpolation=cv2.INTER_AREA)
                seconds = camera.frame_indices[pick] / demo.fps
                label = f"{demo.goal} {camera.name} t={seconds:.1f}s" if k == 0 else f"t={seconds:.1f}s"
                cv2.putText(tile, label, (3, 10), cv2.FONT_HERSHEY_SIMPLEX, 0.28, (255, 255, 255), 1, cv2.LINE_AA)
                tiles.append(tile)
            rows.append(np.concatenate(tiles, axis=1))
    return np.concatenate(rows, axis=0)


def main(out: Path, folders: list[Path]) -> None:
    image = sheet(folders)
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), image[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 80])
    print(f"{out} {image.shape[1]}x{image.shape[0]} {out.stat().st_size // 1024} KiB")


if __name__ == "__main__":
    if len(sys.argv) < 3:
        raise SystemExit(__doc__)
    main(Path(sys.argv[1]), [Path(p) for p in sys.argv[2:]])
