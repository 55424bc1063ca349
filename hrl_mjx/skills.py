"""Frozen skills for Klimek et al.'s baseline (paper section 3): a reacher and a gripper policy, each
trained beforehand as a flat run on its own reward, act in turn as the manager picks them.

`switch_worker` turns them into one worker `Level` whose input is the raw observation and the manager's
alpha (1: reacher, 0: gripper), or over K sub-tasks its one-hot weights (one skill per sub-task); it acts with the chosen skill's mean action and is not trained,
so its log-probability, entropy and value are zero. The app reads the skills from their run folders
(hrl_mjx.runs.load_skill) and hands the Level to the trainer.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp

from hrl_mjx.agents.networks import Level
from hrl_mjx.config import TrainConfig
from hrl_mjx.rollout import normalize, worker_input

SKILL_ALPHA = {"reacher_run": 1.0, "gripper_run": 0.0}  # eq. 17: alpha = 1 is r_reacher alone


@dataclasses.dataclass(frozen=True)
class Skill:
  level: Level  # the flat run's worker
  cfg: TrainConfig
  params: Any  # {"params": worker params, "normalizer": observation statistics}


def switch_worker(*skills: Skill) -> Level:
  """A worker that acts as skill i where the manager picked sub-task i: for two skills (reacher, gripper) where
  alpha (the last input) is 1 and 0; for K > 2, the one-hot weights (the last K inputs) name it."""
  k = len(skills)
  picks = 1 if k == 2 else k  # the manager's inputs at the end of x: alpha, or K weights
  keys = ("reacher", "gripper") if k == 2 else tuple(f"skill_{i}" for i in range(k))  # the params' (and checkpoints') names

  def act(i: int, p, obs):
    skill = skills[i]
    if skill.cfg.flat_subtask is None:  # a two-sub-task skill trained at flat_alpha (reacher 1, gripper 0)
      weights = jnp.full(obs.shape[:-1], skill.cfg.flat_alpha)
    else:  # trained on its own sub-task alone: its weights one-hot, as it saw them
      weights = jnp.broadcast_to(jax.nn.one_hot(i, k), obs.shape[:-1] + (k,))
    x = worker_input(skill.cfg, normalize(skill.cfg, p["normalizer"], obs), weights)
    return skill.level.mode(skill.level.dist(p["params"], x))

  def dist(params, x):
    obs, chosen = x[..., :-picks], x[..., -picks:]
    index = jnp.where(chosen[..., 0] > 0.5, 0, 1) if k == 2 else jnp.argmax(chosen, axis=-1)
    actions = jnp.stack([act(i, params[key], obs) for i, key in enumerate(keys)])  # [K, ..., action]
    return jnp.take_along_axis(actions, index[None, ..., None], axis=0)[0]

  frozen = {key: skill.params for key, skill in zip(keys, skills)}
  zeros = lambda a: jnp.zeros(a.shape[:-1])  # noqa: E731
  return Level(init=lambda key: frozen, dist=dist, value=lambda p, x: zeros(x), sample=lambda key, a: a,
               mode=lambda a: a, log_prob=lambda a, d: zeros(a), entropy=zeros)
