"""The paper's grasp task: the arm-claw scene (assets/arm_claw.xml) and its brax-API env, GraspEnv.

Importing this package names the scene and the config without importing JAX or MuJoCo; `GraspEnv`,
`arm_ik` and the scripted grasp load on first use.
"""

import os

SCENE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "assets", "arm_claw.xml")  # the one place it is named

from hrl_mjx.tasks.grasp.config import GraspConfig, default_config  # noqa: E402

__all__ = ["SCENE", "GraspConfig", "GraspEnv", "arm_ik", "default_config", "make_env"]


def make_env(config: GraspConfig | None = None) -> "GraspEnv":
  """The registry's factory: a GraspEnv of `config` (default: GraspConfig())."""
  from hrl_mjx.tasks.grasp.env import GraspEnv

  return GraspEnv(config)


def __getattr__(name):
  if name in ("GraspEnv", "arm_ik"):
    from hrl_mjx.tasks.grasp import env

    return getattr(env, name)
  raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
