"""`caster videos generate` with the scripted generator: files, decodable mp4s, truth
sidecars, the contact sheet and the JSON summary, in-process and with worker processes."""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest
import yaml

from caster_core.cli.videos import parse_seeds
from caster_core.depthfile import load_depth
from caster_core.errors import BadInputError
from caster_core.testing.fixtures import tiny_task
from caster_core.truthfile import load_truth
from caster_core.videofile import read_video


def caster(*args: str) -> subprocess.CompletedProcess[str]:
    """Run the ``caster`` command in a fresh interpreter."""
    code = "import sys; from caster_core.cli.main import main; sys.exit(main())"
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=300)


@pytest.fixture
def task_file(tmp_path):
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(tiny_task().model_dump(mode="json"), sort_keys=False))
    return path


@pytest.mark.parametrize("jobs", [1, 2])
def test_generate_writes_videos_truth_and_a_contact_sheet(tmp_path, task_file, jobs) -> None:
    out = tmp_path / "videos"
    done = caster("videos", "generate", str(task_file), "--generator", "scripted", "--seeds", "0-2", "--out", str(out),
                  "--width", "80", "--height", "60", "--frames", "10", "--fps", "12", "--set", "profile=poor",
                  "--set", "depth=metric", "--jobs", str(jobs))
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    assert summary["videos"] == 3 and summary["size"] == [80, 60] and summary["workers"] == jobs
    assert summary["seconds_per_video"] > 0
    for seed in range(3):
        frames, fps = read_video(out / f"seed_{seed:03d}.mp4")
        assert frames.shape == (10, 60, 80, 3) and fps == pytest.approx(12.0)
        with np.load(out / f"seed_{seed:03d}.depth.npz") as data:
            assert data["first_mm"].dtype == np.uint16 and str(data["kind"]) == "metric"  # depth: metric -> mm
        depth = load_depth(out / f"seed_{seed:03d}.depth.npz")
        assert depth.shape == (10, 60, 80) and depth.dtype == np.float32 and depth.max() > 0
        truth = load_truth(out, f"seed_{seed:03d}")
        assert truth.object_names == ("block", "bowl", "mug") and truth.knobs["wrong_goal_rate"] == 0.35
        meta = json.loads((out / f"seed_{seed:03d}.json").read_text())
        assert meta["provenance"]["profile"] == "poor" and "wrong_goal" not in meta["provenance"]
    sheet = cv2.imread(str(out / "contact_sheet.png"))
    assert sheet.shape[0] == 3 * (150 + 2) and sheet.shape[1] == 6 * (200 + 2)


def test_bad_arguments_are_one_line_errors(tmp_path, task_file) -> None:
    done = caster("videos", "generate", str(task_file), "--generator", "scripted", "--out", str(tmp_path), "--set", "profile=awful")
    assert done.returncode == 2 and "profile" in done.stderr and "Traceback" not in done.stderr
    done = caster("videos", "generate", str(task_file), "--generator", "scriptd", "--out", str(tmp_path))
    assert done.returncode == 2 and "scripted" in done.stderr  # did you mean
    assert parse_seeds("0-2,5, 7") == [0, 1, 2, 5, 7]
    for bad in ("", "3-1", "a", "-2"):
        with pytest.raises(BadInputError):
            parse_seeds(bad)
