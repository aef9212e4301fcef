"""Robot descriptions by name: where the URDF is and which joints and frames matter.

Models come from installed packages, never from the network: the Franka Panda is the one of
``example-robot-data`` (PyPI), found through that distribution's installed files. Add an arm by
adding a :class:`RobotDescription` to :data:`ROBOTS`.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from importlib import metadata
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError, MissingFileError


@dataclass(frozen=True)
class RobotDescription:
    """A robot arm with a parallel gripper.

    ``arm_joints`` are the ``J`` joints the simulator and kinematics drive, in order;
    ``finger_joints`` the gripper's prismatic joints (open at ``finger_open_m`` each, closed at
    0); ``tcp_frame`` the tool-centre-point frame ``T`` between the fingers; ``home_q`` a
    comfortable start configuration ``(J,)`` rad; ``base_link`` the URDF's root link (frame B).
    """

    name: str
    urdf_path: Path
    package_dir: Path
    base_link: str
    tcp_frame: str
    arm_joints: tuple[str, ...]
    finger_joints: tuple[str, ...]
    finger_open_m: float
    home_q: tuple[float, ...]

    @property
    def num_joints(self) -> int:
        return len(self.arm_joints)

    @property
    def home(self) -> NDArray[np.float64]:
        return np.array(self.home_q, dtype=np.float64)

    def urdf_text(self) -> str:
        """The URDF with ``package://`` mesh URIs replaced by absolute paths."""
        return self.urdf_path.read_text(encoding="utf-8").replace("package://", f"{self.package_dir}/")


def _example_robot_data_root() -> Path:
    """``<site-packages>/cmeel.prefix/share/example-robot-data`` of the installed distribution."""
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError as exc:
        raise MissingFileError(
            "the robot models of example-robot-data are not installed",
            "pip install example-robot-data (caster-core depends on it)",
        ) from exc
    for file in dist.files or ():
        if file.name == "panda.urdf" and "panda_description" in file.parts:
            urdf = Path(str(dist.locate_file(file)))
            # .../share/example-robot-data/robots/panda_description/urdf/panda.urdf
            return urdf.parents[3]
    raise MissingFileError("example-robot-data is installed but has no Panda URDF", "reinstall example-robot-data")


def _panda() -> RobotDescription:
    share = _example_robot_data_root()
    return RobotDescription(
        name="panda",
        urdf_path=share / "robots" / "panda_description" / "urdf" / "panda.urdf",
        # package://example-robot-data/robots/... resolves against the folder above share/.
        package_dir=share.parent,
        base_link="panda_link0",
        tcp_frame="panda_hand_tcp",
        arm_joints=tuple(f"panda_joint{i}" for i in range(1, 8)),
        finger_joints=("panda_finger_joint1", "panda_finger_joint2"),
        finger_open_m=0.04,
        home_q=(0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785),
    )


ROBOTS: dict[str, Callable[[], RobotDescription]] = {"panda": _panda}
"""Robot name -> a function returning its description."""


@cache
def robot_description(name: str) -> RobotDescription:
    """The robot called ``name`` (as a scene's ``robot.name`` gives it)."""
    if name not in ROBOTS:
        close = difflib.get_close_matches(name, list(ROBOTS), n=1)
        hint = (f"did you mean '{close[0]}'? " if close else "") + f"known robots: {', '.join(sorted(ROBOTS))}"
        raise BadInputError(f"robot.name: no robot named '{name}'", hint)
    description = ROBOTS[name]()
    if not description.urdf_path.is_file():
        raise MissingFileError(f"robot '{name}': URDF not found at {description.urdf_path}", "reinstall example-robot-data")
    return description
