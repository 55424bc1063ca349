"""hrl_mjx: hierarchical PPO for robot grasping, with the grasp scene stepped in parallel by MJX."""

import contextlib
import ctypes.util
import importlib.abc
import importlib.util
import io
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


# MuJoCo reads MUJOCO_GL once, when it is first imported (by a task's env): choose before that.
if (_gl := default_mujoco_gl()) is not None:
  os.environ["MUJOCO_GL"] = _gl


# On CPU, XLA can hang for good at a few hundred envs and more (2-core machine, jax 0.10): two of
# jaxlib's batched LAPACK Cholesky kernels (MJX's Newton solver) each wait on the intra-op thread
# pool for work that only the pool's other, equally blocked thread could run. With XLA's
# concurrency-optimised scheduler off it does not happen (docs/reliability.md). The GPU backend
# ignores xla_cpu_ flags; a value the user sets in XLA_FLAGS is kept.
CPU_SCHEDULER_FLAG = "--xla_cpu_enable_concurrency_optimized_scheduler=false"


def with_cpu_scheduler_flag(flags: str) -> str:
  """XLA_FLAGS with CPU_SCHEDULER_FLAG added, unless the flags already set that option."""
  if CPU_SCHEDULER_FLAG.split("=")[0] in flags:
    return flags
  return f"{flags} {CPU_SCHEDULER_FLAG}".strip()


# XLA reads XLA_FLAGS when JAX first starts a backend, after this import.
os.environ["XLA_FLAGS"] = with_cpu_scheduler_flag(os.environ.get("XLA_FLAGS", ""))


# MJX prints "Failed to import warp: ..." and "Failed to import mujoco_warp: ..." when it is imported where
# NVIDIA Warp, an optional backend that hrl_mjx does not use, is missing: every run's first two lines. The
# finder below runs that one module with those two lines dropped (anything else it prints still shows).
WARP_NOISE = ("Failed to import warp:", "Failed to import mujoco_warp:")


class _QuietWarp(importlib.abc.MetaPathFinder):
  def find_spec(self, name, path=None, target=None):
    if name != "mujoco.mjx.warp":
      return None
    sys.meta_path.remove(self)  # once: the real finders locate the module
    spec = importlib.util.find_spec(name)
    if spec is None or spec.loader is None:
      return spec
    run = spec.loader.exec_module

    def exec_module(module):
      out = io.StringIO()
      try:
        with contextlib.redirect_stdout(out):
          run(module)
      finally:
        kept = [line for line in out.getvalue().splitlines(keepends=True) if not line.startswith(WARP_NOISE)]
        sys.stdout.write("".join(kept))
    spec.loader.exec_module = exec_module
    return spec


if "mujoco.mjx.warp" not in sys.modules:
  sys.meta_path.insert(0, _QuietWarp())
