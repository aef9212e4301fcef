"""Small synthetic videos made in code, for the contract checks and the tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

__all__ = ["moving_square", "write_check_videos", "CHECK_PATTERN"]

CHECK_PATTERN = "seed_{seed:03d}.mp4"
"""File names :func:`write_check_videos` writes, one per seed."""


def moving_square(
    num_frames: int = 20, width: int = 80, height: int = 60, seed: int = 0
) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
    """A textured square sliding left to right over a textured background.

    Returns ``frames`` ``uint8 (T, H, W, 3)`` RGB and a matching ``depth`` ``float32 (T, H, W)``
    in metres (background 1.0 m, square 0.8 m). Blocky 4x4-pixel textures survive mp4 coding.
    ``seed`` picks the textures and the square's row, so seeds give different videos.
    """
    rng = np.random.default_rng(seed)
    background = np.kron(rng.integers(30, 120, size=(height // 4 + 1, width // 4 + 1, 3)), np.ones((4, 4, 1)))
    background = background[:height, :width].astype(np.uint8)
    side = max(4, min(width, height) // 3)
    texture = np.kron(rng.integers(150, 256, size=(side // 4 + 1, side // 4 + 1, 3)), np.ones((4, 4, 1)))
    texture = texture[:side, :side].astype(np.uint8)
    row = int(rng.integers(0, height - side + 1))
    frames = np.repeat(background[None], num_frames, axis=0)
    depth = np.full((num_frames, height, width), 1.0, dtype=np.float32)
    for t in range(num_frames):
        col = round(t * (width - side) / max(num_frames - 1, 1))
        frames[t, row : row + side, col : col + side] = texture
        depth[t, row : row + side, col : col + side] = 0.8
    return frames, depth


def write_check_videos(folder: Path) -> dict[str, object]:
    """Write 3 mp4 clips (20 frames, 80x60, 10 fps; seeds 0-2) into ``folder``, with a depth
    sidecar for seed 0, and return the ``files`` config that reads them by pattern."""
    from caster_core.videofile import write_mp4

    folder = Path(folder)
    for seed in range(3):
        frames, depth = moving_square(20, 80, 60, seed=seed)
        path = folder / CHECK_PATTERN.format(seed=seed)
        write_mp4(path, frames, 10.0)
        if seed == 0:
            np.savez_compressed(path.with_name(path.stem + ".depth.npz"), depth=depth)
    return {"pattern": str(folder / CHECK_PATTERN)}
