"""Reading and writing video files (OpenCV). Frames are ``uint8 (T, H, W, 3)`` RGB."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError, MissingFileError

FRAME_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")


def write_mp4(path: str | os.PathLike[str], frames: NDArray[np.uint8], fps: float) -> None:
    """Write ``frames`` ``(T, H, W, 3)`` RGB as an MPEG-4 (``mp4v``) file at ``fps``."""
    import cv2

    frames = np.asarray(frames, dtype=np.uint8)
    T, H, W, _ = frames.shape
    writer = cv2.VideoWriter(os.fspath(path), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (W, H))
    if not writer.isOpened():
        raise OSError(f"cannot open a video writer for {path}")
    try:
        for frame in frames:
            writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    finally:
        writer.release()


def read_video(path: str | os.PathLike[str]) -> tuple[NDArray[np.uint8], float]:
    """Frames ``(T, H, W, 3)`` RGB and fps of a video file.

    Raises :class:`MissingFileError` when the file is absent and :class:`BadInputError` when it
    cannot be decoded or holds no frames.
    """
    import cv2

    path = Path(path)
    if not path.is_file():
        raise MissingFileError(f"video file not found: {path}")
    capture = cv2.VideoCapture(os.fspath(path))
    try:
        if not capture.isOpened():
            raise BadInputError(f"cannot decode video {path}", "is it a valid mp4/avi/mkv file?")
        fps = float(capture.get(cv2.CAP_PROP_FPS) or 0.0)
        frames = []
        while True:
            ok, frame = capture.read()
            if not ok:
                break
            frames.append(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))
    finally:
        capture.release()
    if not frames:
        raise BadInputError(f"video {path} holds no decodable frames", "is the file empty or truncated?")
    return np.stack(frames), fps


def read_frame_folder(path: str | os.PathLike[str]) -> NDArray[np.uint8]:
    """Frames ``(T, H, W, 3)`` RGB from a folder of images, in file-name order."""
    import cv2

    path = Path(path)
    if not path.is_dir():
        raise MissingFileError(f"frame folder not found: {path}")
    files = sorted(p for p in path.iterdir() if p.suffix.lower() in FRAME_SUFFIXES)
    if not files:
        raise BadInputError(f"frame folder {path} holds no images", f"expected files ending in {', '.join(FRAME_SUFFIXES)}")
    frames = []
    for file in files:
        image = cv2.imread(os.fspath(file), cv2.IMREAD_COLOR)
        if image is None:
            raise BadInputError(f"cannot decode image {file}", "is it a valid image file?")
        frames.append(cv2.cvtColor(image, cv2.COLOR_BGR2RGB))
    shapes = {f.shape for f in frames}
    if len(shapes) > 1:
        raise BadInputError(f"images in {path} differ in size: {sorted(shapes)}", "all frames must be one size")
    return np.stack(frames)
