"""The test suite renders offscreen. MuJoCo reads ``MUJOCO_GL`` once, at its first import, and
takes a blank or unset value for GLFW, which needs a display; some test modules import mujoco
before anything imports caster_mujoco (which sets the same default)."""

import os
import sys

if sys.platform.startswith("linux") and not os.environ.get("MUJOCO_GL", "").strip():
    os.environ["MUJOCO_GL"] = "egl"
