"""Pick-and-place on the arm-claw scene: grasp the box, carry it to a target drawn per episode (on the
table or in the air), and hold it there. Three sub-tasks: reach, grasp, place.

Importing this package names the config without importing JAX or MuJoCo; `PickPlaceEnv` loads on first use.
"""

from hrl_mjx.tasks.grasp import SCENE
from hrl_mjx.tasks.pick_place.config import PickPlaceConfig, default_config

__all__ = ["SCENE", "PickPlaceConfig", "PickPlaceEnv", "default_config", "make_env"]


def make_env(config: PickPlaceConfig | None = None) -> "PickPlaceEnv":
  """The registry's factory: a PickPlaceEnv of `config` (default: PickPlaceConfig())."""
  from hrl_mjx.tasks.pick_place.env import PickPlaceEnv

  return PickPlaceEnv(config)


def __getattr__(name):
  if name == "PickPlaceEnv":
    from hrl_mjx.tasks.pick_place.env import PickPlaceEnv

    return PickPlaceEnv
  raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
