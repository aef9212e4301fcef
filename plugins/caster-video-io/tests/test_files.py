"""The ``files`` VideoGenerator: sources, config validation, errors and depth sidecars."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from caster_core.depthfile import save_depth
from caster_core.errors import BadInputError, ConfigError, MissingFileError
from caster_core.registry import Registry
from caster_core.testing.fixtures import tiny_observation, tiny_task
from caster_core.types import Video
from caster_core.videofile import write_mp4
from caster_video_io.files import FilesVideoGenerator, depth_sidecar
from caster_video_io.fixtures import moving_square
from caster_video_io.specs import FILES

OBSERVATION = tiny_observation()  # 64 x 48


def build(**config: object) -> FilesVideoGenerator:
    return FILES.create(config)


def generate(generator: FilesVideoGenerator, seed: int = 0, num_frames: int = 9, fps: float = 12.0) -> Video:
    return generator.generate(tiny_task(), OBSERVATION, seed, num_frames, fps)


def write_indexed_folder(folder: Path, count: int, suffix: str = ".png", size: tuple[int, int] = (32, 24)) -> Path:
    """A frame folder whose frame k is uniformly grey level 10 k + 5 (k < 25)."""
    folder.mkdir(parents=True)
    for k in range(count):
        image = np.full((size[1], size[0], 3), 10 * k + 5, dtype=np.uint8)
        cv2.imwrite(str(folder / f"frame_{k:04d}{suffix}"), image)
    return folder


def levels(video: Video) -> list[int]:
    return [int(round(float(f.mean()))) for f in video.frames]


@pytest.fixture
def clips(tmp_path: Path) -> list[Path]:
    """Two mp4 clips, 20 frames of 80x60 at 10 fps."""
    paths = []
    for seed in range(2):
        path = tmp_path / f"clip_{seed}.mp4"
        write_mp4(path, moving_square(20, 80, 60, seed=seed)[0], 10.0)
        paths.append(path)
    return paths


# --- reading videos --------------------------------------------------------------------------


def test_paths_give_one_video_per_seed_with_provenance(clips: list[Path]) -> None:
    generator = build(paths=[str(p) for p in clips])
    videos = [generate(generator, seed) for seed in (0, 1)]
    for seed, video in enumerate(videos):
        assert video.frames.shape == (9, 48, 64, 3) and video.fps == 12.0 and video.depth is None
        provenance = json.loads(json.dumps(dict(video.provenance)))
        assert provenance == {
            "generator": "files",
            "seed": seed,
            "source": str(clips[seed]),
            "source_kind": "video",
            "source_fps": 10.0,
            "source_num_frames": 20,
            "source_size": [80, 60],
            "time_mode": "stretch",
            "space_mode": "stretch",
            "source_box": [0, 0, 80, 60],
            "num_frames": 9,
            "fps": 12.0,
            "size": [64, 48],
            "depth_source": None,
            "depth": None,
        }
    assert not np.array_equal(videos[0].frames, videos[1].frames)


def test_stretch_keeps_the_first_and_last_frames_of_an_mp4(clips: list[Path]) -> None:
    source = moving_square(20, 80, 60, seed=0)[0]
    video = generate(build(paths=[str(clips[0])]), num_frames=5, fps=24.0)
    small = np.stack([cv2.resize(f, (64, 48), interpolation=cv2.INTER_AREA) for f in source[[0, -1]]])
    error = np.abs(video.frames[[0, -1]].astype(int) - small.astype(int)).mean(axis=(1, 2, 3))
    assert np.all(error < 6), error  # mp4 coding noise only
    assert np.abs(video.frames[2].astype(int) - small[0].astype(int)).mean() > 6  # the square moved


def test_relative_pattern_is_resolved_against_the_current_directory(
    clips: list[Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    generator = build(pattern="clip_{seed}.mp4")
    monkeypatch.chdir("/")  # resolved when built, not at each call
    video = generate(generator, seed=1)
    assert video.provenance["source"] == str(tmp_path / "clip_1.mp4")


def test_pattern_with_format_spec(tmp_path: Path) -> None:
    videos = tmp_path / "videos"
    write_indexed_folder(videos / "seed_007", 3)
    video = generate(build(pattern=str(videos / "seed_{seed:03d}")), seed=7)
    assert video.provenance["source"] == str(videos / "seed_007")


def test_frame_folder_at_frames_fps(tmp_path: Path) -> None:
    folder = write_indexed_folder(tmp_path / "clip", 10)
    # real_time at 20 fps over 10 frames at frames_fps = 10: source position i / 2, then hold
    video = generate(build(paths=[str(folder)], frames_fps=10.0, time_mode="real_time"), num_frames=24, fps=20.0)
    expected = [10 * min((i + 1) // 2, 9) + 5 for i in range(24)]
    assert levels(video) == expected
    assert video.provenance["source_kind"] == "frame_folder" and video.provenance["source_fps"] == 10.0
    assert video.frames.shape == (24, 48, 64, 3)


def test_jpg_frame_folder_in_name_order(tmp_path: Path) -> None:
    folder = write_indexed_folder(tmp_path / "jpgs", 5, suffix=".jpg")
    video = generate(build(paths=[str(folder)]), num_frames=5, fps=24.0)
    assert levels(video) == [5, 15, 25, 35, 45]


def test_same_seed_twice_is_identical(clips: list[Path]) -> None:
    generator = build(paths=[str(p) for p in clips])
    a, b = generate(generator, 0), generate(generator, 0)
    assert np.array_equal(a.frames, b.frames) and dict(a.provenance) == dict(b.provenance)


# --- config validation -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "config, match",
    [
        ({}, "exactly one of 'paths'"),
        ({"paths": ["a.mp4"], "pattern": "v_{seed}.mp4"}, "exactly one of 'paths'"),
        ({"paths": []}, "paths"),
        ({"pattern": "videos/clip.mp4"}, "must use the field {seed}"),
        ({"pattern": "videos/{name}_{seed}.mp4"}, "must use the field {seed}"),
        ({"pattern": "videos/{}.mp4"}, "must use the field {seed}"),
        ({"pattern": "videos/{seed"}, "not a valid format string"),
        ({"pattern": "videos/{seed:q}.mp4"}, "not a valid format string"),
        ({"pattern": "v_{seed}.mp4", "time_mode": "slow"}, "time_mode"),
        ({"pattern": "v_{seed}.mp4", "frames_fps": 0}, "frames_fps"),
    ],
)
def test_bad_configs_are_rejected(config: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        FILES.validate_config(config)


def test_config_round_trips_through_json() -> None:
    config = FILES.validate_config({"paths": ["a.mp4", "frames/b"], "time_mode": "real_time"})
    assert FILES.validate_config(json.loads(config.model_dump_json())) == config
    assert config.paths == (Path("a.mp4"), Path("frames/b"))


# --- errors ----------------------------------------------------------------------------------


def test_seed_past_the_configured_paths(clips: list[Path]) -> None:
    generator = build(paths=[str(p) for p in clips])
    with pytest.raises(BadInputError, match=r"no video for seed 2: 2 videos are configured") as info:
        generate(generator, seed=2)
    assert "num_videos" in info.value.hint
    with pytest.raises(BadInputError, match="seed must be a whole number >= 0"):
        generate(generator, seed=-1)


def test_pattern_seed_without_a_file_says_how_many_match(clips: list[Path], tmp_path: Path) -> None:
    generator = build(pattern=str(tmp_path / "clip_{seed}.mp4"))
    with pytest.raises(MissingFileError, match=r"no video for seed 5: .*clip_5.mp4 does not exist") as info:
        generate(generator, seed=5)
    assert info.value.hint.startswith("2 files match the pattern")
    with pytest.raises(MissingFileError) as info:
        generate(build(pattern=str(tmp_path / "nothing_{seed}.mp4")))
    assert "nothing matches the pattern" in info.value.hint


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(MissingFileError, match=r"video for seed 0 not found: .*absent.mp4") as info:
        generate(build(paths=[str(tmp_path / "absent.mp4")]))
    assert "paths[0]" in info.value.hint


def test_empty_file(tmp_path: Path) -> None:
    (tmp_path / "empty.mp4").touch()
    with pytest.raises(BadInputError, match=r"seed 0: video file .*empty.mp4 is empty \(0 bytes\)"):
        generate(build(paths=[str(tmp_path / "empty.mp4")]))


@pytest.mark.parametrize("damage", ["noise", "truncated"])
def test_undecodable_file(tmp_path: Path, damage: str) -> None:
    path = tmp_path / "bad.mp4"
    if damage == "noise":
        path.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    else:
        write_mp4(path, moving_square(20, 80, 60)[0], 10.0)
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(BadInputError, match=r"^seed 0: (cannot decode video|video) .*bad.mp4") as info:
        generate(build(paths=[str(path)]))
    assert "\n" not in str(info.value) and info.value.hint


def test_single_image_is_not_a_video(tmp_path: Path) -> None:
    cv2.imwrite(str(tmp_path / "still.png"), np.zeros((8, 8, 3), dtype=np.uint8))
    with pytest.raises(BadInputError, match="single image, not a video"):
        generate(build(paths=[str(tmp_path / "still.png")]))


def test_folder_without_images(tmp_path: Path) -> None:
    (tmp_path / "frames").mkdir()
    (tmp_path / "frames" / "notes.txt").write_text("no frames here")
    with pytest.raises(BadInputError, match=r"seed 0: frame folder .*frames holds no images"):
        generate(build(paths=[str(tmp_path / "frames")]))


def test_bad_request_is_rejected_before_any_file_is_read(tmp_path: Path) -> None:
    generator = build(paths=[str(tmp_path / "absent.mp4")])
    with pytest.raises(BadInputError, match="num_frames"):
        generate(generator, num_frames=0)
    with pytest.raises(BadInputError, match="fps"):
        generate(generator, fps=-1.0)


# --- depth sidecars --------------------------------------------------------------------------


def test_depth_sidecar_is_loaded_and_standardized(tmp_path: Path) -> None:
    frames, depth = moving_square(20, 80, 60, seed=3)
    write_mp4(tmp_path / "clip.mp4", frames, 10.0)
    depth[0, 0, 0] = np.nan  # unknown
    np.savez(tmp_path / "clip.depth.npz", depth=depth)
    video = generate(build(paths=[str(tmp_path / "clip.mp4")]), num_frames=39, fps=24.0)
    assert video.depth is not None and video.depth.shape == (39, 48, 64) and video.depth.dtype == np.float32
    assert set(np.unique(video.depth).tolist()) <= {0.0, np.float32(0.8), 1.0}
    assert video.depth[0, 0, 0] == 0.0
    assert video.provenance["depth_source"] == str(tmp_path / "clip.depth.npz")
    assert video.provenance["depth"] == "unmarked"  # a plain array says nothing of its kind
    # the square's depth moves with the square: at the last frame it is at the right edge
    assert np.all(video.depth[-1][:, -5:].min(axis=0) < 0.9) and np.all(video.depth[-1][:, :5].min(axis=0) == 1.0)


def test_depth_sidecar_of_a_frame_folder(tmp_path: Path) -> None:
    folder = write_indexed_folder(tmp_path / "clip", 4)
    depth = (1.0 + np.arange(4, dtype=np.float32))[:, None, None] * np.ones((4, 24, 32), dtype=np.float32)
    np.savez(tmp_path / "clip.depth.npz", depth=depth)
    assert depth_sidecar(folder) == tmp_path / "clip.depth.npz"
    video = generate(build(paths=[str(folder)]), num_frames=4, fps=24.0)
    assert video.depth is not None
    assert [float(d.mean()) for d in video.depth] == [1.0, 2.0, 3.0, 4.0]


@pytest.mark.parametrize("kind", ["metric", "relative"])
def test_compact_depth_sidecars_as_caster_writes_them(tmp_path: Path, kind: str) -> None:
    frames, depth = moving_square(20, 80, 60, seed=3)
    write_mp4(tmp_path / "clip.mp4", frames, 10.0)
    save_depth(tmp_path / "clip.depth.npz", depth, kind)  # e.g. caster videos generate's seed_XXX.depth.npz
    video = generate(build(paths=[str(tmp_path / "clip.mp4")]), num_frames=20, fps=10.0)
    assert video.depth is not None and video.depth.dtype == np.float32 and video.depth.shape == (20, 48, 64)
    values = np.unique(video.depth)  # 0.8 m and 1.0 m, within 0.5 mm or float16 precision
    assert len(values) == 2 and np.allclose(values, [0.8, 1.0], atol=5e-4)
    assert video.provenance["depth"] == kind  # kept, so the run directory stores it the same way
    assert generate(build(paths=[str(tmp_path / "clip.mp4")])).provenance["depth"] == kind


@pytest.mark.parametrize(
    "write, match",
    [
        (lambda p, d: np.savez(p, other=d), "has no array 'depth'"),
        (lambda p, d: np.savez(p, depth=d[:, :-1]), r"is \(20, 59, 80\) but the video is"),
        (lambda p, d: np.savez(p, depth=-d), "negative values"),
        (lambda p, d: p.write_bytes(b"this is not an npz archive"), "cannot read depth file"),
        (lambda p, d: np.save(open(p, "wb"), d), "not an .npz archive"),
    ],
)
def test_bad_depth_sidecars(tmp_path: Path, write, match: str) -> None:
    frames, depth = moving_square(20, 80, 60)
    write_mp4(tmp_path / "clip.mp4", frames, 10.0)
    write(tmp_path / "clip.depth.npz", depth)
    with pytest.raises(BadInputError, match=match):
        generate(build(paths=[str(tmp_path / "clip.mp4")]))


# --- packaging -------------------------------------------------------------------------------


def test_entry_point_is_installed_and_ok() -> None:
    entry = Registry.discover().find("files", "video_generator")
    assert entry.ok and entry.distribution == "caster-video-io" and entry.spec is FILES


def test_spec_module_imports_nothing_heavy() -> None:
    code = "import sys, caster_video_io.specs; sys.exit(bool({'cv2', 'caster_video_io.files'} & set(sys.modules)))"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_folder_with_frames_of_different_sizes(tmp_path: Path) -> None:
    folder = write_indexed_folder(tmp_path / "mixed", 2)
    cv2.imwrite(str(folder / "frame_0009.png"), np.zeros((10, 10, 3), dtype=np.uint8))
    with pytest.raises(BadInputError, match=r"^seed 0: images in .*mixed differ in size"):
        generate(build(paths=[str(folder)]))
