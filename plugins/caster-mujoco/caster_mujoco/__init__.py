"""caster-mujoco: the MuJoCo physics twin (Simulator ``mujoco``).

Importing the package imports nothing heavy; the plugin spec is in :mod:`caster_mujoco.specs`.
On Linux it defaults ``MUJOCO_GL`` to ``egl`` (headless offscreen rendering) when the variable
is unset or blank (MuJoCo takes a blank value for GLFW, which needs a display), because MuJoCo
reads it once, when ``mujoco`` is first imported.
"""

from __future__ import annotations

import os
import sys

if sys.platform.startswith("linux"):
    if not os.environ.get("MUJOCO_GL", "").strip():
        os.environ["MUJOCO_GL"] = "egl"
