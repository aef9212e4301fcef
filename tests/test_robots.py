import pytest

from caster_core.errors import BadInputError
from caster_core.robots import robot_description


def test_panda_is_found_offline_with_meshes():
    panda = robot_description("panda")
    assert panda.urdf_path.is_file() and panda.num_joints == 7 and panda.home.shape == (7,)
    text = panda.urdf_text()
    assert "package://" not in text
    assert (panda.package_dir / "example-robot-data/robots/panda_description/meshes/collision/link0.stl").is_file()


def test_unknown_robot_suggests():
    with pytest.raises(BadInputError, match="no robot named 'pnda'") as info:
        robot_description("pnda")
    assert "did you mean 'panda'" in info.value.hint
