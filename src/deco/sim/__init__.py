"""DECO-Sim: a MuJoCo bimanual dexterous simulator with tactile pads, scripted experts and demo recording.

Importing `deco.sim` selects headless EGL rendering on Linux unless `MUJOCO_GL` is already set; MuJoCo
reads the variable when it is first imported, so this has to happen before any `import mujoco`.
"""

from __future__ import annotations

import os
import sys

if sys.platform.startswith("linux"):
    os.environ.setdefault("MUJOCO_GL", "egl")
