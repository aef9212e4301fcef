from pathlib import Path

import pytest

from caster_core.errors import MissingFileError, SpecError
from caster_core.pipeline.spec import apply_overrides
from caster_core.yamlio import load_yaml


def test_overrides_parse_yaml_values_and_create_parents():
    data = {"name": "a", "stages": {"optimizer": {"plugin": "cem"}}}
    out = apply_overrides(data, ["stages.optimizer.population=128", "seed=3", "stages.new.flag=true", "name=b c"])
    assert out["stages"]["optimizer"] == {"plugin": "cem", "population": 128}
    assert out["seed"] == 3 and out["stages"]["new"] == {"flag": True} and out["name"] == "b c"
    assert data["stages"]["optimizer"] == {"plugin": "cem"}, "the input must not change"


@pytest.mark.parametrize("bad", ["novalue", "=3", "name.sub=1"])
def test_bad_overrides_are_spec_errors(bad):
    with pytest.raises(SpecError):
        apply_overrides({"name": "a"}, [bad])


def test_malformed_yaml_reports_line(tmp_path: Path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: a\nstages:\n  video_generator: {plugin: files\n  x: 1\n")
    with pytest.raises(SpecError) as info:
        load_yaml(path)
    assert f"{path}:" in info.value.message and "malformed YAML" in info.value.message
    line = int(info.value.message.split(f"{path}:")[1].split(":")[0])
    assert 3 <= line <= 5


def test_missing_file(tmp_path: Path):
    with pytest.raises(MissingFileError, match="not found"):
        load_yaml(tmp_path / "nope.yaml")
