"""Colour and place words in object descriptions: 'a yellow banana', 'the glass on the left'.

Colours become sRGB prototypes, compared with pixels up to shading (a lit surface's colour is
the prototype scaled in linear RGB) in CIE Lab (OpenCV's 8-bit scale: L 0-255, a and b 0-255
around 128); place words say where in the picture an object is, to tell look-alike objects
apart.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

COLOUR_WORDS: dict[str, tuple[int, int, int]] = {
    "red": (200, 40, 40), "green": (50, 170, 60), "blue": (40, 80, 210), "yellow": (240, 215, 50),
    "orange": (245, 140, 20), "purple": (130, 50, 160), "violet": (130, 50, 160), "pink": (240, 150, 180),
    "brown": (140, 95, 55), "wooden": (150, 110, 70), "wicker": (150, 115, 75), "black": (30, 30, 32),
    "white": (240, 240, 235), "grey": (130, 130, 135), "gray": (130, 130, 135), "silver": (195, 195, 200),
    "metal": (190, 192, 198), "steel": (190, 192, 198), "beige": (235, 220, 190), "cream": (240, 230, 200),
    "cyan": (60, 190, 210), "turquoise": (70, 180, 190), "teal": (40, 130, 130), "navy": (30, 40, 110),
    "gold": (220, 180, 60), "tan": (210, 180, 140), "glass": (190, 210, 230), "transparent": (190, 210, 230),
}
"""sRGB (0-255) of the colour and material words a description may use."""

SHADES: dict[str, float] = {"light": 0.45, "pale": 0.45, "dark": -0.45, "deep": -0.35}
"""Words that lighten (mix with white) or darken (mix with black) the colour word after them,
by this share."""

PLACES: dict[str, tuple[int, int]] = {
    "left": (0, 1), "right": (0, -1), "far": (1, 1), "back": (1, 1), "behind": (1, 1),
    "near": (1, -1), "front": (1, -1), "closer": (1, -1),
}
"""Place words: (axis of the picture, 0 = across (u) and 1 = up (v, up the image is farther),
sign: +1 prefers smaller u (left) or smaller v (higher in the picture, farther away))."""

SIZES: dict[str, tuple[str, int]] = {
    "tall": ("height", 1), "high": ("height", 1), "flat": ("height", -1), "low": ("height", -1), "short": ("height", -1),
    "big": ("area", 1), "large": ("area", 1), "small": ("area", -1), "little": ("area", -1), "tiny": ("area", -1),
}
"""Size words: (what, +1 the most / -1 the least): ``height`` above the table, ``area`` in the
picture."""


@dataclass(frozen=True)
class Description:
    """What a description says: colour prototypes ``(C, 3)`` (sRGB, 0-255), place and size
    preferences."""

    colours_rgb: NDArray[np.float64]
    places: tuple[tuple[int, int], ...]
    sizes: tuple[tuple[str, int], ...] = ()

    @property
    def has_colour(self) -> bool:
        return len(self.colours_rgb) > 0


def to_lab(rgb: NDArray[np.uint8]) -> NDArray[np.float64]:
    """Lab ``(..., 3)`` (OpenCV 8-bit scale) of sRGB ``uint8 (..., 3)``."""
    rgb = np.asarray(rgb, np.uint8)
    if rgb.size == 0:
        return np.zeros(rgb.shape, np.float64)
    flat = rgb.reshape(-1, 1, 3)
    return cv2.cvtColor(flat, cv2.COLOR_RGB2LAB).reshape(rgb.shape).astype(np.float64)


def parse(description: str) -> Description:
    """The colours and places named in ``description`` (case and punctuation ignored)."""
    words = re.findall(r"[a-z]+", description.lower())
    colours: list[NDArray[np.float64]] = []
    for i, word in enumerate(words):
        if word in COLOUR_WORDS:
            colour = np.array(COLOUR_WORDS[word], float)
            shade = SHADES.get(words[i - 1], 0.0) if i > 0 else 0.0
            colour = colour + shade * (255.0 - colour) if shade > 0 else colour * (1.0 + shade)
            colours.append(colour)
    places = tuple(PLACES[w] for w in words if w in PLACES)
    sizes = tuple(SIZES[w] for w in words if w in SIZES)
    return Description(colours_rgb=np.array(colours, float).reshape(-1, 3), places=places, sizes=sizes)


def _linear(srgb: NDArray[np.float64]) -> NDArray[np.float64]:
    c = np.asarray(srgb, float) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _srgb(linear: NDArray[np.float64]) -> NDArray[np.float64]:
    c = np.clip(linear, 0.0, 1.0)
    return 255.0 * np.where(c <= 0.0031308, c * 12.92, 1.055 * c ** (1 / 2.4) - 0.055)


def colour_distance(rgb: NDArray[np.float64], prototypes: NDArray[np.float64], lightness_weight: float,
                    shading: tuple[float, float]) -> NDArray[np.float64]:
    """Distances ``(N, C)`` of sRGB colours ``(N, 3)`` to prototypes ``(C, 3)`` (0-255): in Lab,
    lightness weighted by ``lightness_weight``, to the prototype scaled in linear RGB by the
    factor in ``shading`` (lo, hi) that fits the colour best (shadow and highlight)."""
    p = _linear(np.asarray(rgb, float).reshape(-1, 3))
    q = _linear(np.asarray(prototypes, float).reshape(-1, 3))
    scale = np.clip(p @ q.T / np.maximum((q * q).sum(axis=1), 1e-9), *shading)  # (N, C)
    shaded = _srgb(scale[..., None] * q[None])  # (N, C, 3)
    lab_p = to_lab(np.clip(np.rint(rgb), 0, 255).astype(np.uint8).reshape(-1, 3))
    lab_q = to_lab(np.clip(np.rint(shaded), 0, 255).astype(np.uint8))
    diff = lab_p[:, None, :] - lab_q
    diff[..., 0] *= lightness_weight
    return np.sqrt((diff**2).sum(axis=-1))
