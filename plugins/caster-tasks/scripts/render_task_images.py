"""Render each paper task's front camera (initial state, MuJoCo twin) to
``docs/images/tasks/<name>.png`` (640x480 PNG).

    MUJOCO_GL=egl .venv/bin/python plugins/caster-tasks/scripts/render_task_images.py [OUT_DIR]
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2  # noqa: E402

from caster_core.registry import Registry  # noqa: E402
from caster_tasks.suite import PaperSuite  # noqa: E402


def main(out_dir: Path) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    suite = PaperSuite()
    simulator = Registry.discover().create("simulator", "mujoco", {"num_threads": 1})
    try:
        for name in suite.names():
            simulator.load(suite.load(name).scene)
            rgb = simulator.render("front").rgb
            path = out_dir / f"{name}.png"
            cv2.imwrite(str(path), rgb[:, :, ::-1], [cv2.IMWRITE_PNG_COMPRESSION, 9])
            print(f"{path} {path.stat().st_size // 1024} KiB")
    finally:
        simulator.close()


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[3] / "docs" / "images" / "tasks")
