"""Videos a browser plays: H.264 (``libx264``), ``yuv420p``, in an MP4 whose ``moov`` atom
comes before ``mdat`` (``movflags=+faststart``), so playback starts before the file is read
to its end. Written through PyAV; the run directory's own videos (MPEG-4 Part 2, ``mp4v``,
:mod:`caster_core.videofile`) are not played by browsers.

The profile is Constrained Baseline (``avc1.42E0..``), which every browser that plays H.264
decodes; odd frame sizes are scaled by a pixel to even ones, as 4:2:0 chroma needs.
"""

from __future__ import annotations

import os
import shutil
import struct
from collections.abc import Iterable
from fractions import Fraction
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError, MissingFileError
from caster_core.pipeline.rundir import atomic_path, file_hash

__all__ = ["DEFAULT_CRF", "Transcoder", "encode_h264", "mp4_boxes", "transcode_h264"]

DEFAULT_CRF = 23
"""x264's constant rate factor (1 best .. 51 smallest; 23 is x264's default, 0, lossless, is not
in the Baseline profile): a 640 x 480 render of 169 frames takes about 70 kB, a fifth of its
``mp4v`` file."""

_PRESET = "veryfast"


def _check_crf(crf: int) -> None:
    if not 1 <= crf <= 51:
        raise BadInputError(f"crf must be 1..51, got {crf}", "1 is the best picture, 23 x264's default, 51 the smallest file")


def _even(n: int) -> int:
    return max(2, n - n % 2)


def encode_h264(frames: Iterable[NDArray[np.uint8]], fps: float, target: Path, *, crf: int = DEFAULT_CRF) -> Path:
    """Encode RGB frames ``uint8 (H, W, 3)`` at ``fps`` into ``target`` (written atomically);
    returns ``target``. Raises :class:`BadInputError` when there are no frames."""
    import av

    if not fps > 0:
        raise BadInputError(f"fps must be > 0, got {fps}")
    _check_crf(crf)
    rate = Fraction(fps).limit_denominator(1001)
    with atomic_path(Path(target)) as tmp:
        with av.open(os.fspath(tmp), mode="w", format="mp4", container_options={"movflags": "+faststart"}) as out:
            stream = None
            for index, rgb in enumerate(frames):
                rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
                if stream is None:
                    stream = out.add_stream("libx264", rate=rate)
                    stream.width, stream.height = _even(rgb.shape[1]), _even(rgb.shape[0])
                    stream.pix_fmt = "yuv420p"
                    stream.options = {"crf": str(crf), "preset": _PRESET, "profile": "baseline"}
                frame = av.VideoFrame.from_ndarray(rgb, format="rgb24")
                frame = frame.reformat(width=stream.width, height=stream.height, format="yuv420p")
                frame.pts = index
                frame.time_base = 1 / rate
                out.mux(stream.encode(frame))
            if stream is None:
                raise BadInputError(f"no frames to encode into {target}")
            out.mux(stream.encode(None))
    return Path(target)


def _decoded(source: Path) -> tuple[Iterable[NDArray[np.uint8]], float]:
    import av

    try:
        container = av.open(os.fspath(source))
        stream = container.streams.video[0]
    except (av.FFmpegError, IndexError) as exc:
        raise BadInputError(f"cannot decode video {source}: {exc}", "is it a valid mp4/avi/mkv file?") from exc
    rate = stream.average_rate or stream.guessed_rate or 24

    def frames() -> Iterable[NDArray[np.uint8]]:
        with container:
            try:
                for frame in container.decode(stream):
                    yield frame.to_ndarray(format="rgb24")
            except av.FFmpegError as exc:
                raise BadInputError(f"cannot decode video {source}: {exc}", "is the file truncated?") from exc

    return frames(), float(rate)


def transcode_h264(source: Path, target: Path, *, crf: int = DEFAULT_CRF) -> Path:
    """``source`` (any video PyAV decodes) re-encoded as H.264 ``yuv420p`` with faststart into
    ``target`` at the source's frame rate; returns ``target``."""
    source = Path(source)
    if not source.is_file():
        raise MissingFileError(f"video file not found: {source}")
    frames, fps = _decoded(source)
    return encode_h264(frames, fps, target, crf=crf)


class Transcoder:
    """:func:`transcode_h264` for many files: a target newer than its source is kept (unless
    ``force``), and a source whose bytes were transcoded before is copied from that output
    (the methods of a bench share their videos)."""

    def __init__(self, *, crf: int = DEFAULT_CRF, force: bool = False) -> None:
        _check_crf(crf)
        self.crf, self.force = crf, force
        self.encoded = self.kept = self.copied = 0
        self._done: dict[str, Path] = {}

    def __call__(self, source: Path, target: Path) -> Path:
        """``target``: ``source`` as H.264, made now, kept, or copied."""
        source, target = Path(source), Path(target)
        digest = file_hash(source)
        earlier = self._done.get(digest)
        if not self.force and target.is_file() and target.stat().st_mtime >= source.stat().st_mtime:
            self.kept += 1
        elif earlier is not None and earlier.is_file():
            with atomic_path(target) as tmp:
                shutil.copyfile(earlier, tmp)
            self.copied += 1
        else:
            transcode_h264(source, target, crf=self.crf)
            self.encoded += 1
        self._done[digest] = target
        return target


def mp4_boxes(path: Path) -> list[str]:
    """The types of an MP4 file's top-level boxes in file order (``ftyp``, ``moov``, ``mdat``,
    ...): faststart means ``moov`` before ``mdat``."""
    names: list[str] = []
    with Path(path).open("rb") as handle:
        size_total = os.fstat(handle.fileno()).st_size
        offset = 0
        while offset + 8 <= size_total:
            handle.seek(offset)
            size, kind = struct.unpack(">I4s", handle.read(8))
            if size == 1:
                size = struct.unpack(">Q", handle.read(8))[0]
            elif size == 0:
                size = size_total - offset
            if size < 8:
                break
            names.append(kind.decode("latin-1"))
            offset += size
    return names
