"""`caster scene build`: a scene from a rendered picture of a task, and its clear errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from caster_core.cli.main import main
from caster_core.pipeline.artifacts import save_observation
from caster_core.registry import Registry


@pytest.fixture(scope="module")
def picture(tmp_path_factory: pytest.TempPathFactory) -> Path:
    registry = Registry.discover()
    simulator = registry.create("simulator", "mujoco")
    simulator.load(registry.create("task_suite", "paper").load("block_in_basket").scene)
    folder = tmp_path_factory.mktemp("picture")
    save_observation(folder, simulator.render("front"))
    return folder / "observation.npz"


def test_the_scene_of_a_task_is_built_from_its_picture(tmp_path: Path, picture: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "scene.yaml"
    assert main(["scene", "build", str(picture), "--task", "block_in_basket", "--out", str(out)]) == 0
    scene = yaml.safe_load(out.read_text())
    shapes = {o["name"]: o["shape"]["type"] for o in scene["objects"]}
    assert shapes == {"block": "box", "basket": "basket", "green_block": "box"}
    block = next(o for o in scene["objects"] if o["name"] == "block")
    assert np.allclose(block["pose"][:2], [0.45, -0.15], atol=0.01)
    with np.load(tmp_path / "scene.masks.npz") as masks:
        assert sorted(masks.files) == ["basket", "block", "green_block"] and masks["block"].any()
    assert (tmp_path / "scene.masks.png").is_file()
    assert "block            box" in capsys.readouterr().out


def test_an_object_not_in_the_picture_writes_no_scene(tmp_path: Path, picture: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "scene.yaml"
    assert main(["scene", "build", str(picture), "--object", "block=a red block", "--object", "ghost=a purple ghost",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "found no ['ghost']" in err and "Traceback" not in err
    assert not out.exists() and (tmp_path / "scene.masks.png").is_file()


def test_bad_arguments_are_clear_errors(tmp_path: Path, picture: Path, capsys: pytest.CaptureFixture[str]) -> None:
    existing = tmp_path / "scene.yaml"
    existing.write_text("kept: true\n")
    assert main(["scene", "build", str(picture), "--object", "block=a red block", "--out", str(existing)]) == 2
    assert "--force" in capsys.readouterr().err and existing.read_text() == "kept: true\n"
    assert main(["scene", "build", str(picture), "--object", "block", "--out", str(tmp_path / "a.yaml")]) == 2
    assert "NAME=DESCRIPTION" in capsys.readouterr().err
    assert main(["scene", "build", str(tmp_path / "absent.npz"), "--object", "a=b", "--out", str(tmp_path / "b.yaml")]) == 2
    assert "no observation file" in capsys.readouterr().err
