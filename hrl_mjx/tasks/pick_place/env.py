"""PickPlaceEnv: grasp the box and hold it at a target drawn per episode; GraspEnv's scene and physics.

The target is a mocap body without collision (a green sphere in renders), placed at reset. Sub-tasks, in
the order the manager's weights take them: reach (eq. 15), grasp (eq. 16 with the hold and lift terms of
experiment=solve) and place (grasped (1 - tanh(place_scale d(object, target)))). Success: the object
within place_tolerance of the target and held between the pads at the episode's last step.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
from mujoco import mjx

from hrl_mjx import rewards
from hrl_mjx.tasks.grasp.env import GraspEnv
from hrl_mjx.tasks.pick_place.config import PickPlaceConfig, default_config

TARGET_RADIUS = 0.012  # the drawn sphere, metres; it touches nothing


class PickPlaceEnv(GraspEnv):
  """GraspEnv with a target: its observation adds the target and the object-to-target vector (6)."""

  subtask_names = ("reach", "grasp", "place")

  def __init__(self, config: PickPlaceConfig | None = None, **overrides):
    super().__init__(config or default_config(), **overrides)
    self._target = self.mj_model.body("target").mocapid[0]

  def _edit_scene(self, spec: mujoco.MjSpec) -> None:
    body = spec.worldbody.add_body(name="target", mocap=True, pos=[0.3, 0.0, 0.02])
    body.add_geom(name="target", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[TARGET_RADIUS, 0, 0],
                  rgba=[0.1, 0.8, 0.2, 0.5], contype=0, conaffinity=0, group=1)

  @property
  def observation_size(self) -> int:
    return super().observation_size + 6

  def _start_extras(self, data: mjx.Data, rng: jax.Array, obj_pos: jax.Array) -> mjx.Data:
    """A target at least target_min_dist (in x, y) from the object's start: the first of 16 draws that is, else
    the farthest of them; on the table (the object's rest height) or, for a share target_air, in the air."""
    cfg = self.config
    k_xy, k_air, k_z = jax.random.split(rng, 3)
    xy = jax.random.uniform(k_xy, (16, 2), minval=jnp.array([cfg.target_x[0], cfg.target_y[0]]),
                            maxval=jnp.array([cfg.target_x[1], cfg.target_y[1]]))
    d = jnp.linalg.norm(xy - obj_pos[:2], axis=-1)
    ok = d >= cfg.target_min_dist
    xy = xy[jnp.where(jnp.any(ok), jnp.argmax(ok), jnp.argmax(d))]
    up = jax.random.uniform(k_z, minval=cfg.target_height[0], maxval=cfg.target_height[1])
    z = self._obj_rest_z + jnp.where(jax.random.uniform(k_air) < cfg.target_air, up, 0.0)
    return data.replace(mocap_pos=data.mocap_pos.at[self._target].set(jnp.concatenate([xy, z[None]])))

  def _evaluate(self, data: mjx.Data, info: dict):
    obs, metrics, subtask, reward = super()._evaluate(data, info)
    cfg = self.config
    target = data.mocap_pos[self._target]
    obj = data.site_xpos[self._obj_site]
    d = rewards.distance(obj, target)
    grasped = metrics["grasped"]
    place = grasped * (1.0 - jnp.tanh(cfg.place_scale * d))
    placed = (d < cfg.place_tolerance).astype(jnp.float32)
    metrics = metrics | {"object_target_dist": d, "placed": placed, "success": grasped * placed,
                         "lift_success": metrics["success"], "reward_place": place}
    subtask = {"reach": subtask["reacher"], "grasp": subtask["gripper"], "place": place}
    obs = jnp.concatenate([obs, target, target - obj])
    return obs, metrics, subtask, reward + cfg.w_place * place
