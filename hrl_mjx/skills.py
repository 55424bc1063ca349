"""Frozen skills for Klimek et al.'s baseline (paper section 3): a reacher and a gripper policy, each
trained beforehand as a flat run on its own reward, act in turn as the manager picks them.

`switch_worker` turns the two into one worker `Level` whose input is the raw observation and the
manager's alpha (1: reacher, 0: gripper); it acts with the chosen skill's mean action and is not trained,
so its log-probability, entropy and value are zero. The app reads the skills from their run folders
(hrl_mjx.runs.load_skill) and hands the Level to the trainer.
"""

from __future__ import annotations

import dataclasses
from typing import Any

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


def switch_worker(reacher: Skill, gripper: Skill) -> Level:
  """A worker that acts as `reacher` where alpha (the last input) is 1 and as `gripper` where it is 0."""

  def act(skill: Skill, p, obs):
    alpha = jnp.full(obs.shape[:-1], skill.cfg.flat_alpha)
    x = worker_input(skill.cfg, normalize(skill.cfg, p["normalizer"], obs), alpha)  # a skill is a two-sub-task flat run
    return skill.level.mode(skill.level.dist(p["params"], x))

  def dist(params, x):
    obs, alpha = x[..., :-1], x[..., -1:]
    return jnp.where(alpha > 0.5, act(reacher, params["reacher"], obs), act(gripper, params["gripper"], obs))

  frozen = {"reacher": reacher.params, "gripper": gripper.params}
  zeros = lambda a: jnp.zeros(a.shape[:-1])  # noqa: E731
  return Level(init=lambda key: frozen, dist=dist, value=lambda p, x: zeros(x), sample=lambda key, a: a,
               mode=lambda a: a, log_prob=lambda a, d: zeros(a), entropy=zeros)
