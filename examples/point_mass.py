"""A task of your own, in one file: a point mass on a plane that must reach a target, stepped by MJX.

    cd examples && python -m hrl_mjx.train task=point_mass:PointMassEnv envs=64 tau=5   # from the CLI
    import point_mass; hrl_mjx.trainer.train("point_mass", {...})                    # from Python

It is a brax `Env` (reset, step, observation_size, action_size) whose `state.info["subtask_rewards"]`
holds two named sub-task rewards, reach and settle, and whose `state.reward` is the task reward. Its
settings are the dataclass that `default_config()` returns: the CLI's `env.*` keys. Importing the
module also registers it as "point_mass" (hrl_mjx.tasks.register). See docs/tasks.md.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
from brax.envs.base import Env, State
from mujoco import mjx

import hrl_mjx.tasks

SCENE = """
<mujoco model="point_mass">
  <option timestep="0.02"/>
  <worldbody>
    <body name="mass">
      <joint name="x" type="slide" axis="1 0 0" damping="0.5"/>
      <joint name="y" type="slide" axis="0 1 0" damping="0.5"/>
      <geom type="sphere" size="0.02" mass="0.1" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="x" ctrlrange="-1 1"/>
    <motor joint="y" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
"""


@dataclasses.dataclass(frozen=True)
class PointMassConfig:
  episode_length: int = 50  # control steps per episode
  target_range: float = 0.3  # the target is drawn uniformly in [-range, range]^2 (metres)

  def __post_init__(self):
    if self.target_range <= 0:
      raise ValueError(f"env.target_range={self.target_range!r} is invalid: must be > 0")


class PointMassEnv(Env):
  subtask_names = ("reach", "settle")  # the manager's alpha weighs reach, 1 - alpha settle

  def __init__(self, config: PointMassConfig | None = None):
    self.config = config or PointMassConfig()
    self.mj_model = mujoco.MjModel.from_xml_string(SCENE)
    self.mjx_model = mjx.put_model(self.mj_model)

  @staticmethod
  def default_config() -> PointMassConfig:
    return PointMassConfig()

  @property
  def observation_size(self) -> int:
    return 6  # position, velocity, target - position

  @property
  def action_size(self) -> int:
    return 2

  @property
  def backend(self) -> str:
    return "mjx"

  @property
  def episode_length(self) -> int:
    return self.config.episode_length

  def reset(self, rng: jax.Array) -> State:
    r = self.config.target_range
    target = jax.random.uniform(rng, (2,), minval=-r, maxval=r)
    data = mjx.make_data(self.mjx_model)
    obs, reward, metrics, sub = self._evaluate(data, target)
    return State(data, obs, reward, jnp.zeros(()), metrics, {"target": target, "subtask_rewards": sub})

  def step(self, state: State, action: jax.Array) -> State:
    data = mjx.step(self.mjx_model, state.pipeline_state.replace(ctrl=jnp.clip(action, -1.0, 1.0)))
    obs, reward, metrics, sub = self._evaluate(data, state.info["target"])
    return state.replace(pipeline_state=data, obs=obs, reward=reward, metrics=metrics,
                         info=state.info | {"subtask_rewards": sub})

  def _evaluate(self, data: mjx.Data, target: jax.Array):
    offset = target - data.qpos
    dist, speed = jnp.linalg.norm(offset), jnp.linalg.norm(data.qvel)
    sub = {"reach": -dist, "settle": -speed}
    metrics = {"target_dist": dist, "reached": (dist < 0.03).astype(jnp.float32)}
    return jnp.concatenate([data.qpos, data.qvel, offset]), 1.0 - jnp.tanh(10.0 * dist), metrics, sub


hrl_mjx.tasks.register("point_mass", PointMassEnv, PointMassEnv.default_config())
