"""PickPlaceConfig: the grasp task's settings and the target's (no JAX, no MuJoCo)."""

from __future__ import annotations

import dataclasses

from hrl_mjx.tasks.grasp.config import GraspConfig


@dataclasses.dataclass(frozen=True)
class PickPlaceConfig(GraspConfig):
  """GraspConfig's keys, with the defaults the place task trains at, and the target's."""

  episode_length: int = 250  # control steps: the scripted grasp takes 165, the carry and the hold the rest
  action_mode: str = "cartesian"  # hand-space moves: the carry is a straight line in them
  reach_shape: str = "tanh"  # d(H, C) as tanh(10 d) - 1 in the reach and grasp sub-task rewards
  grip_grasp: float = 1.0  # the grasp sub-task pays for holding ...
  grip_lift: float = 4.0  # ... and for lifting, as experiment=solve's r_gripper
  grip_close_radius: float = 0.03  # and for closing the claw only near the object
  # Targets: the object's centre is to be brought there and held. x, y uniform in this region (metres from
  # the arm base), at least target_min_dist from where the object starts; a share target_air of them in
  # the air, target_height above the object's rest height, the rest on the table.
  target_x: tuple[float, float] = (0.25, 0.42)
  target_y: tuple[float, float] = (-0.15, 0.15)
  target_min_dist: float = 0.08
  target_air: float = 0.5
  target_height: tuple[float, float] = (0.05, 0.15)
  place_tolerance: float = 0.02  # success: the object within this of the target, held, at the last step
  place_scale: float = 10.0  # the place reward: grasped (1 - tanh(place_scale d(object, target)))
  w_place: float = 4.0  # the task reward's weight of that term (beside w_reach, w_grasp, w_lift)

  def __post_init__(self):
    super().__post_init__()
    checks = [
        ("target_x", self.target_x[0] <= self.target_x[1], "a (low, high) pair with low <= high"),
        ("target_y", self.target_y[0] <= self.target_y[1], "a (low, high) pair with low <= high"),
        ("target_height", 0 <= self.target_height[0] <= self.target_height[1], "a (low, high) pair, 0 <= low <= high"),
        ("target_min_dist", self.target_min_dist >= 0, ">= 0 (metres)"),
        ("target_air", 0.0 <= self.target_air <= 1.0, "in [0, 1] (the share of targets in the air)"),
        ("place_tolerance", self.place_tolerance > 0, "> 0 (metres)"),
        ("place_scale", self.place_scale > 0, "> 0"),
        ("w_place", self.w_place >= 0, ">= 0"),
    ]
    for key, ok, allowed in checks:
      if not ok:
        raise ValueError(f"env.{key}={getattr(self, key)!r} is invalid: must be {allowed}")


def default_config() -> PickPlaceConfig:
  return PickPlaceConfig()
