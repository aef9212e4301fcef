"""The ``files`` VideoGenerator: reads the video a user already has for each seed.

A source is a video file (mp4, or anything OpenCV decodes) or a folder of png/jpg frames (in
file-name order, at ``frames_fps``). It is brought onto the requested clock (``time_mode``) and
the observation's size (``space_mode``: by default ``stretch``, the whole frame resized, as an
image-to-video model resizes the picture it starts from) by
:func:`caster_core.standardize.standardize_video`.

Depth: a file ``<stem>.depth.npz`` next to the source (``seed_000.mp4`` -> ``seed_000.depth.npz``;
for a frame folder ``clip/`` -> ``clip.depth.npz``) with one map per source frame ``(N, H_s, W_s)``
is resampled with the frames (nearest neighbour): either an array ``depth`` (float, metres) or
the compact form caster writes (:mod:`caster_core.depthfile`, e.g. the ``seed_XXX.depth.npz`` of
``caster videos generate``). Non-finite values become 0 (unknown); negative values are an error.
The provenance's ``depth`` is the file's kind (``metric`` or ``relative``) when the file says
it, ``unmarked`` for a plain ``depth`` array, so the run directory keeps a compact file's kind
(a plain array is stored as float16 there).
"""

from __future__ import annotations

import glob
import math
import os
import string
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from caster_core.depthfile import DEPTH_KEYS, DepthKind, decode_depth
from caster_core.errors import BadInputError, CasterError, MissingFileError
from caster_core.specs import TaskSpec
from caster_core.standardize import check_clock, source_box, standardize_video
from caster_core.types import Observation, Video
from caster_core.videofile import FRAME_SUFFIXES, read_frame_folder, read_video
from caster_video_io.specs import FilesConfig

__all__ = ["FilesVideoGenerator", "depth_sidecar"]

NAME = "files"


def depth_sidecar(source: Path) -> Path:
    """Where the optional depth of ``source`` lives: ``<stem>.depth.npz`` for a file,
    ``<folder name>.depth.npz`` beside a frame folder."""
    stem = source.name if source.is_dir() else source.stem
    return source.with_name(stem + ".depth.npz")


def _with_seed(exc: CasterError, seed: int) -> CasterError:
    """The same error class with the seed named in front of the message."""
    return type(exc)(f"seed {seed}: {exc.message}", exc.hint)


class FilesVideoGenerator:
    """Returns, for seed ``i``, the user's ``i``-th video resampled to the requested clock and size.

    Relative paths are resolved against the current directory when the generator is built.
    """

    def __init__(self, config: FilesConfig) -> None:
        self._config = config
        base = Path.cwd()
        self._paths = None if config.paths is None else tuple(base / p.expanduser() for p in config.paths)
        self._pattern = None if config.pattern is None else os.fspath(base / config.pattern.expanduser())

    @property
    def config(self) -> FilesConfig:
        return self._config

    def source_for(self, seed: int) -> Path:
        """The (absolute) path configured for ``seed``; raises if there is none or it is absent."""
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise BadInputError(f"seed must be a whole number >= 0, got {seed!r}")
        if self._paths is not None:
            count = len(self._paths)
            if seed >= count:
                raise BadInputError(
                    f"no video for seed {seed}: {count} video{'s are' if count != 1 else ' is'} configured "
                    f"(paths[0..{count - 1}], seeds 0..{count - 1})",
                    "add paths, or ask for fewer videos (num_videos in the pipeline spec)",
                )
            path = self._paths[seed]
            if not path.exists():
                raise MissingFileError(
                    f"video for seed {seed} not found: {path}",
                    f"check paths[{seed}]; relative paths are resolved against the current directory",
                )
            return path
        assert self._pattern is not None
        path = Path(self._pattern.format(seed=seed))
        if not path.exists():
            raise MissingFileError(f"no video for seed {seed}: {path} does not exist", self._pattern_hint())
        return path

    def _pattern_hint(self) -> str:
        assert self._pattern is not None
        wildcard = "".join(
            glob.escape(literal) + ("*" if field is not None else "")
            for literal, field, _, _ in string.Formatter().parse(self._pattern)
        )
        found = sorted(glob.glob(wildcard))
        if not found:
            return f"nothing matches the pattern {self._pattern!r}: check the folder and the file names"
        return (
            f"{len(found)} file{'s match' if len(found) != 1 else ' matches'} the pattern (e.g. "
            f"{Path(found[0]).name}): ask for fewer videos or add the missing ones"
        )

    def _read(self, path: Path, seed: int) -> tuple[NDArray[np.uint8], float | None, str]:
        """Frames ``(N, H_s, W_s, 3)``, their frame rate (None when the file has none) and the
        kind of source (``"video"`` or ``"frame_folder"``)."""
        try:
            if path.is_dir():
                return read_frame_folder(path), float(self._config.frames_fps), "frame_folder"
            if path.stat().st_size == 0:
                raise BadInputError(
                    f"video file {path} is empty (0 bytes)", "copy or export the video again; the file has no data"
                )
            if path.suffix.lower() in FRAME_SUFFIXES:
                raise BadInputError(
                    f"{path} is a single image, not a video",
                    "give a video file, or a folder holding the frames as images",
                )
            frames, fps = read_video(path)
        except CasterError as exc:
            raise _with_seed(exc, seed) from exc
        return frames, (fps if math.isfinite(fps) and fps > 0 else None), "video"

    def _read_depth(self, sidecar: Path, shape: tuple[int, ...], seed: int) -> tuple[NDArray[np.float32], DepthKind | None]:
        """The sidecar's depth ``float32 (N, H_s, W_s)``, 0 where unknown, and its kind (None
        for a plain ``depth`` array)."""
        try:
            loaded = np.load(sidecar, allow_pickle=False)
        except (OSError, ValueError, EOFError) as exc:
            raise BadInputError(
                f"seed {seed}: cannot read depth file {sidecar} ({type(exc).__name__})",
                "write it with numpy.savez(path, depth=array), or remove it",
            ) from exc
        if not isinstance(loaded, np.lib.npyio.NpzFile):
            raise BadInputError(
                f"seed {seed}: depth file {sidecar} is not an .npz archive",
                "write it with numpy.savez(path, depth=array)",
            )
        with loaded:
            if not set(DEPTH_KEYS) & set(loaded.files):
                raise BadInputError(
                    f"seed {seed}: depth file {sidecar} has no array 'depth' (nor {', '.join(DEPTH_KEYS[:-1])}; it has {sorted(loaded.files)})",
                    "write it with numpy.savez(path, depth=array)",
                )
            try:
                depth, kind = decode_depth(loaded)
            except BadInputError as exc:
                raise BadInputError(f"seed {seed}: depth file {sidecar}: {exc.message}", exc.hint) from exc
            except (ValueError, TypeError, KeyError) as exc:
                raise BadInputError(f"seed {seed}: depth in {sidecar} is not numeric ({exc})") from exc
        if depth.shape != shape:
            raise BadInputError(
                f"seed {seed}: depth in {sidecar} is {depth.shape} but the video is (T, H, W) = {shape}",
                "the depth needs one (H, W) map in metres per source frame",
            )
        depth = np.where(np.isfinite(depth), depth, np.float32(0.0))
        if np.any(depth < 0):
            raise BadInputError(
                f"seed {seed}: depth in {sidecar} has negative values (min {float(depth.min()):.3g})",
                "depth is distance in metres, >= 0, with 0 where unknown",
            )
        return depth, kind

    def generate(
        self, task: TaskSpec, observation: Observation, seed: int, num_frames: int, fps: float
    ) -> Video:
        """Seed ``seed``'s video as ``num_frames`` frames at ``fps``, ``observation.rgb``'s size.

        ``task`` is not used (the video is whatever the file shows). Raises
        :class:`~caster_core.errors.BadInputError` (or its :class:`MissingFileError`) with a hint
        for a bad request, a seed without a video, a missing, empty or undecodable file, a
        folder without images, or a malformed depth file.
        """
        check_clock(num_frames, fps)
        path = self.source_for(seed)
        frames, source_fps, source_kind = self._read(path, seed)
        sidecar = depth_sidecar(path)
        depth, depth_kind = self._read_depth(sidecar, frames.shape[:3], seed) if sidecar.is_file() else (None, None)
        height, width = observation.rgb.shape[:2]
        try:
            out_frames, out_depth = standardize_video(
                frames,
                source_fps if source_fps is not None else float("nan"),
                num_frames,
                fps,
                (width, height),
                self._config.time_mode,
                depth,
                self._config.space_mode,
            )
        except BadInputError as exc:
            raise BadInputError(f"seed {seed}: {path}: {exc.message}", exc.hint) from exc
        provenance: dict[str, Any] = {
            "generator": NAME,
            "seed": int(seed),
            "source": os.fspath(path),
            "source_kind": source_kind,
            "source_fps": source_fps,
            "source_num_frames": int(frames.shape[0]),
            "source_size": [int(frames.shape[2]), int(frames.shape[1])],
            "time_mode": self._config.time_mode,
            "space_mode": self._config.space_mode,
            "source_box": list(source_box((frames.shape[2], frames.shape[1]), (width, height), self._config.space_mode)),
            "num_frames": int(num_frames),
            "fps": float(fps),
            "size": [int(width), int(height)],
            "depth_source": os.fspath(sidecar) if depth is not None else None,
            "depth": None if depth is None else (depth_kind or "unmarked"),
        }
        return Video(frames=out_frames, fps=float(fps), depth=out_depth, provenance=provenance)
