"""Object textures as MuJoCo materials.

A scene texture becomes an RGB image and a 2-D MuJoCo texture mapped per part (MuJoCo spreads
one copy over each face of a primitive; meshes get a cube projection, since convex parts carry
no texture coordinates). The image is repeated so that one period (a checker square, a stripe,
a noise cell, or the whole image for image textures) covers about ``period_m`` on a part whose
largest extent is ``L``: ``texrepeat = L / image_period``. The object's colour is not used
under a texture except for its alpha.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray

from caster_core.errors import BadInputError, MissingFileError
from caster_core.scene import ImageTexture, ProceduralTexture
from caster_core.shapes import GeomPart

CELL_PX = 16
NOISE_CELLS = 8


def _rgb(colour: tuple[float, ...]) -> NDArray[np.uint8]:
    return np.round(np.clip(np.asarray(colour[:3], float), 0.0, 1.0) * 255.0).astype(np.uint8)


def texture_image(texture: ProceduralTexture | ImageTexture) -> tuple[NDArray[np.uint8], float]:
    """The texture's image ``uint8 (H, W, 3)`` and the surface length (m) one copy covers."""
    if isinstance(texture, ImageTexture):
        import cv2

        path = Path(texture.path)
        if not path.is_file():
            raise MissingFileError(f"texture file not found: {path}", "paths in a scene file are relative to its folder")
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise BadInputError(f"cannot decode texture image {path}", "use a PNG or JPEG file")
        return np.ascontiguousarray(image[..., ::-1]), float(texture.period_m)
    a, b = _rgb(texture.colors[0]), _rgb(texture.colors[1])
    if texture.type == "checker":
        cells = np.array([[0, 1], [1, 0]])
    elif texture.type == "stripes":
        cells = np.array([[0, 1]])  # bands across the image's u axis, which maps to the part's x
    else:
        cells = np.random.default_rng(texture.seed).integers(0, 2, size=(NOISE_CELLS, NOISE_CELLS))
    image = np.where(cells[..., None] == 0, a, b).astype(np.uint8)
    image = np.repeat(np.repeat(image, CELL_PX, axis=0), CELL_PX, axis=1)
    return image, float(texture.period_m) * cells.shape[1]


def part_extent(part: GeomPart) -> float:
    """Largest full extent (m) of a part."""
    s = part.size
    if part.kind == "box":
        return float(max(s))
    if part.kind == "cylinder":
        return float(max(2.0 * s[0], s[1]))
    if part.kind == "capsule":
        return float(s[1] + 2.0 * s[0])
    if part.kind == "sphere":
        return float(2.0 * s[0])
    if part.kind == "ellipsoid":
        return float(2.0 * max(s))
    vertices = np.asarray(part.vertices, float)
    return float(np.ptp(vertices, axis=0).max())


def add_texture(spec: mujoco.MjSpec, name: str, texture: ProceduralTexture | ImageTexture) -> float:
    """Add the texture's images to ``spec`` as ``name`` (2-D) and ``name/cube``; return the
    surface length (m) one copy covers."""
    image, period_m = texture_image(texture)
    height, width = image.shape[:2]
    for suffix, kind in (("", mujoco.mjtTexture.mjTEXTURE_2D), ("/cube", mujoco.mjtTexture.mjTEXTURE_CUBE)):
        tex = spec.add_texture(name=name + suffix, type=kind, width=width, height=height, nchannel=3)
        tex.data = image.tobytes()
    return period_m


def add_material(spec: mujoco.MjSpec, name: str, texture_name: str, part: GeomPart, period_m: float, alpha: float) -> None:
    """A material ``name`` showing ``texture_name`` on ``part`` at about ``period_m`` per copy."""
    repeat = max(part_extent(part) / period_m, 1e-3)
    cube = part.kind == "mesh"
    material = spec.add_material(name=name, rgba=[1.0, 1.0, 1.0, alpha], texrepeat=[repeat, repeat], texuniform=cube)
    material.textures[int(mujoco.mjtTextureRole.mjTEXROLE_RGB)] = texture_name + ("/cube" if cube else "")
