"""hrl_mjx: hierarchical PPO for robot grasping, with the grasp scene stepped in parallel by MJX."""

import ctypes.util
import os
import sys

__version__ = "0.1.0"


def default_mujoco_gl(environ=os.environ, platform: str = sys.platform, find_library=ctypes.util.find_library,
                      nvidia: bool | None = None) -> str | None:
  """The headless OpenGL backend for MuJoCo's renderer where none is chosen: None keeps MuJoCo's own
  choice (MUJOCO_GL already set, a display, not Linux, or no library found).

  egl on an NVIDIA machine; on a CPU machine osmesa, or Mesa's EGL (software rendering) where
  libOSMesa is missing, as on the CI machine.
  """
  if "MUJOCO_GL" in environ or environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY") or not platform.startswith("linux"):
    return None
  if nvidia is None:
    nvidia = os.path.exists("/proc/driver/nvidia") or os.path.exists("/dev/nvidiactl")
  order = ("EGL",) if nvidia else ("OSMesa", "EGL")
  for lib in order:
    if find_library(lib):
      return lib.lower()
  return None


# MuJoCo reads MUJOCO_GL once, when it is first imported (by hrl_mjx.envs): choose before that.
if (_gl := default_mujoco_gl()) is not None:
  os.environ["MUJOCO_GL"] = _gl
