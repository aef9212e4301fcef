"""caster_core.calibration: X_WC from a picture of an AprilTag board, checked against the
camera a synthetic picture was made with."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from caster_core.calibration import BoardSpec, board_image, camera_pose
from caster_core.errors import BadInputError
from caster_core.geometry import pose_to_matrix
from caster_core.scene import CameraSpec
from caster_core.types import CameraIntrinsics

PPM, MARGIN = 4000.0, 40


def picture(board: BoardSpec, intrinsics: CameraIntrinsics, X_WC: np.ndarray) -> np.ndarray:
    """What the camera sees of the printed board lying at X_WB on a grey table."""
    printed = board_image(board, PPM, MARGIN)
    X_CB = np.linalg.inv(X_WC) @ pose_to_matrix(np.asarray(board.X_WB))
    # board-image pixel (u, v) -> board point ((u - margin) / ppm, (v - margin) / ppm, 0)
    S = np.array([[1 / PPM, 0, -MARGIN / PPM], [0, 1 / PPM, -MARGIN / PPM], [0, 0, 1]])
    H = intrinsics.K @ np.column_stack([X_CB[:3, 0], X_CB[:3, 1], X_CB[:3, 3]]) @ S
    grey = cv2.warpPerspective(printed, H, (intrinsics.width, intrinsics.height), borderValue=128)
    return np.repeat(grey[..., None], 3, axis=2)


@pytest.mark.parametrize("position", [(1.0, 0.0, 0.62), (0.9, 0.3, 0.5), (0.5, -0.4, 0.8)])
def test_the_camera_pose_is_recovered_from_the_board(position) -> None:
    board = BoardSpec(X_WB=(0.45, -0.1, 0.0, 0.0, 1.0, 0.0, 0.0))  # face up: B's z into the table
    camera = CameraSpec(name="view", width=640, height=480, fovy_deg=45.0, position=position, look_at=(0.5, -0.03, 0.0))
    intrinsics, X_WC = camera.intrinsics(), camera.X_WC()
    found = camera_pose(picture(board, intrinsics, X_WC), intrinsics, board)
    assert found.markers == 12 and found.rms_px < 1.0
    assert np.linalg.norm(found.X_WC[:3, 3] - X_WC[:3, 3]) < 0.01
    angle = np.degrees(np.arccos(np.clip((np.trace(found.X_WC[:3, :3].T @ X_WC[:3, :3]) - 1) / 2, -1, 1)))
    assert angle < 1.0


def test_a_picture_without_the_board_is_a_clear_error() -> None:
    intrinsics = CameraIntrinsics.from_fov(64, 48, np.radians(45.0))
    with pytest.raises(BadInputError, match="no DICT_APRILTAG_36h11 marker"):
        camera_pose(np.full((48, 64, 3), 128, np.uint8), intrinsics, BoardSpec())
