"""The camera's pose ``X_WC`` from a printed AprilTag board (``cv2.aruco``).

A :class:`BoardSpec` describes the board (an AprilTag 36h11 grid by default) and where it lies
in ``W``: ``X_WB``. The board frame ``B`` has its origin at the outer corner of the first
marker (top left as printed), x along the printed rows, y down the printed columns and z into
the board (for a board lying face up on the table, z points down). :func:`camera_pose` finds
the markers in a picture and solves for the camera.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError
from caster_core.geometry import matrix_to_pose, pose_to_matrix
from caster_core.types import CameraIntrinsics

F = NDArray[np.float64]

__all__ = ["BoardPose", "BoardSpec", "board_image", "camera_pose"]


@dataclass(frozen=True)
class BoardSpec:
    """A grid of ``markers_x`` x ``markers_y`` square markers of side ``marker_m`` (m) with
    ``gap_m`` between them, from the ``cv2.aruco`` dictionary ``dictionary``, lying at
    ``X_WB`` ``[x, y, z, qw, qx, qy, qz]`` in ``W``."""

    markers_x: int = 4
    markers_y: int = 3
    marker_m: float = 0.04
    gap_m: float = 0.01
    dictionary: str = "DICT_APRILTAG_36h11"
    X_WB: tuple[float, float, float, float, float, float, float] = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.markers_x < 1 or self.markers_y < 1 or self.marker_m <= 0 or self.gap_m < 0:
            raise BadInputError("a board needs at least one marker of positive size", "for example BoardSpec(4, 3, 0.04, 0.01)")
        if not hasattr(cv2.aruco, self.dictionary):
            raise BadInputError(f"no cv2.aruco dictionary '{self.dictionary}'", "for example DICT_APRILTAG_36h11 or DICT_4X4_50")

    def grid(self) -> cv2.aruco.GridBoard:
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.GridBoard((self.markers_x, self.markers_y), self.marker_m, self.gap_m, dictionary)

    @property
    def size_m(self) -> tuple[float, float]:
        """The markers' extent (m) along x and y of ``B``."""
        return (self.markers_x * self.marker_m + (self.markers_x - 1) * self.gap_m,
                self.markers_y * self.marker_m + (self.markers_y - 1) * self.gap_m)


@dataclass(frozen=True)
class BoardPose:
    """``X_WC`` ``(4, 4)``, the markers found and the RMS reprojection error (px) of the fit."""

    X_WC: F
    markers: int
    rms_px: float


def board_image(board: BoardSpec, pixels_per_m: float = 4000.0, margin_px: int = 40) -> NDArray[np.uint8]:
    """The board to print, ``uint8 (H, W)`` grey, ``margin_px`` white around the markers; print
    it at ``pixels_per_m`` (4000 px/m = 101.6 dpi) so that markers are ``marker_m`` wide."""
    w, h = board.size_m
    size = (int(round(w * pixels_per_m)) + 2 * margin_px, int(round(h * pixels_per_m)) + 2 * margin_px)
    return board.grid().generateImage(size, marginSize=margin_px, borderBits=1)


def camera_pose(rgb: NDArray[np.uint8], intrinsics: CameraIntrinsics, board: BoardSpec,
                distortion: F | None = None) -> BoardPose:
    """The camera pose that sees ``board`` as in ``rgb`` ``uint8 (H, W, 3)``: markers found by
    ``cv2.aruco.ArucoDetector``, then a PnP fit of all their corners. Raises BadInputError when
    no marker is found."""
    grey = cv2.cvtColor(np.asarray(rgb, np.uint8), cv2.COLOR_RGB2GRAY)
    grid = board.grid()
    parameters = cv2.aruco.DetectorParameters()
    parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector = cv2.aruco.ArucoDetector(grid.getDictionary(), parameters)
    corners, ids, _ = detector.detectMarkers(grey)
    if ids is None or len(ids) == 0:
        raise BadInputError(f"no {board.dictionary} marker of the board in the picture",
                            "the whole board should be in view, flat, lit evenly and at least ~20 px per marker")
    object_points, image_points = grid.matchImagePoints(corners, ids)
    if object_points is None or len(object_points) < 4:
        raise BadInputError("the markers found are not on this board", "check the board's dictionary and grid size")
    dist = np.zeros(5) if distortion is None else np.asarray(distortion, float)
    ok, rvec, tvec = cv2.solvePnP(object_points, image_points, intrinsics.K, dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise BadInputError("the board's pose could not be solved", "use a sharper picture with more of the board in view")
    rvec, tvec = cv2.solvePnPRefineLM(object_points, image_points, intrinsics.K, dist, rvec, tvec)
    projected, _ = cv2.projectPoints(object_points, rvec, tvec, intrinsics.K, dist)
    rms = float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - image_points.reshape(-1, 2)) ** 2, axis=1))))
    X_CB = np.eye(4)
    X_CB[:3, :3] = cv2.Rodrigues(rvec)[0]
    X_CB[:3, 3] = tvec.ravel()
    X_WC = pose_to_matrix(np.asarray(board.X_WB, float)) @ np.linalg.inv(X_CB)
    X_WC = pose_to_matrix(matrix_to_pose(X_WC))  # re-orthonormalized
    return BoardPose(X_WC=X_WC, markers=int(len(ids)), rms_px=rms)
