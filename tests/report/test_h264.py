"""The transcoder: what it writes decodes as H.264 yuv420p, with the moov atom before mdat
(faststart), at the source's frame rate and even frame sizes; the Transcoder keeps up-to-date
outputs and copies those of identical sources."""

from __future__ import annotations

import os
from pathlib import Path

import av
import numpy as np
import pytest

from caster_core.errors import BadInputError, MissingFileError
from caster_core.report.h264 import Transcoder, encode_h264, mp4_boxes, transcode_h264
from caster_core.videofile import write_mp4


def frames(count: int = 12, height: int = 25, width: int = 33) -> np.ndarray:
    """A bright square moving over a gradient: odd sizes, as cameras never give but crops do."""
    t = np.zeros((count, height, width, 3), np.uint8)
    t[..., 0] = np.linspace(0, 255, width, dtype=np.uint8)
    for i in range(count):
        t[i, 5:12, 2 + 2 * i:9 + 2 * i] = 255
    return t


def probe(path: Path) -> dict[str, object]:
    with av.open(os.fspath(path)) as container:
        stream = container.streams.video[0]
        decoded = [f.to_ndarray(format="rgb24") for f in container.decode(stream)]
        ctx = stream.codec_context
        return {"codec": ctx.name, "pix_fmt": ctx.pix_fmt, "profile": ctx.profile, "size": (stream.width, stream.height),
                "fps": float(stream.average_rate), "frames": len(decoded), "first": decoded[0]}


def test_encoded_frames_are_h264_yuv420p_with_faststart(tmp_path: Path) -> None:
    out = encode_h264(frames(), 12.0, tmp_path / "a.mp4")
    info = probe(out)
    assert info["codec"] == "h264" and info["pix_fmt"] == "yuv420p" and "Baseline" in str(info["profile"])
    assert info["size"] == (32, 24) and info["frames"] == 12 and info["fps"] == pytest.approx(12.0)
    boxes = mp4_boxes(out)
    assert "moov" in boxes and "mdat" in boxes and boxes.index("moov") < boxes.index("mdat"), boxes
    assert not list(tmp_path.glob(".tmp-*"))  # written atomically


def test_an_mp4v_file_is_transcoded_at_its_frame_rate(tmp_path: Path) -> None:
    source = tmp_path / "source.mp4"
    write_mp4(source, frames(20, 48, 64), 24.0)  # how the run directory writes videos
    with av.open(os.fspath(source)) as container:
        assert container.streams.video[0].codec_context.name == "mpeg4"
    out = transcode_h264(source, tmp_path / "out.mp4")
    info = probe(out)
    assert info["codec"] == "h264" and info["size"] == (64, 48) and info["frames"] == 20
    assert info["fps"] == pytest.approx(24.0)
    boxes = mp4_boxes(out)
    assert boxes.index("moov") < boxes.index("mdat")
    assert abs(info["first"].astype(int) - frames(1, 48, 64)[0].astype(int)).mean() < 8  # the picture survives


def test_mp4_boxes_of_a_file_without_faststart(tmp_path: Path) -> None:
    source = tmp_path / "plain.mp4"
    write_mp4(source, frames(), 12.0)
    boxes = mp4_boxes(source)
    assert boxes.index("mdat") < boxes.index("moov")  # OpenCV's writer puts the index last


def test_transcoder_keeps_copies_and_forces(tmp_path: Path) -> None:
    a, b = tmp_path / "a.mp4", tmp_path / "b.mp4"
    write_mp4(a, frames(), 12.0)
    b.write_bytes(a.read_bytes())  # the same video in a second run directory
    transcode = Transcoder()
    first = transcode(a, tmp_path / "out" / "a.mp4")
    second = transcode(b, tmp_path / "out" / "b.mp4")
    assert (transcode.encoded, transcode.copied) == (1, 1) and first.read_bytes() == second.read_bytes()
    transcode(a, first)
    assert transcode.kept == 1
    forced = Transcoder(force=True)
    forced(a, first)
    assert forced.encoded == 1 and probe(first)["codec"] == "h264"


def test_bad_input(tmp_path: Path) -> None:
    with pytest.raises(BadInputError, match="no frames"):
        encode_h264([], 24.0, tmp_path / "empty.mp4")
    assert not (tmp_path / "empty.mp4").exists()
    for crf in (0, 60):  # 0, lossless, is not in the Baseline profile
        with pytest.raises(BadInputError, match="crf"):
            Transcoder(crf=crf)
    with pytest.raises(MissingFileError):
        transcode_h264(tmp_path / "missing.mp4", tmp_path / "x.mp4")
    (tmp_path / "junk.mp4").write_bytes(b"not a video")
    with pytest.raises(BadInputError, match="cannot decode"):
        transcode_h264(tmp_path / "junk.mp4", tmp_path / "x.mp4")
