"""Frozen skills for Klimek et al.'s baseline (paper section 3): a reacher and a gripper policy, each
trained beforehand as a flat run on its own reward, act in turn as the manager picks them.

    python -m hrl_mjx.train experiment=klimek reacher_run=R gripper_run=G

`switch_worker` turns the two runs into one worker `Level` whose input is the raw observation and
the manager's alpha (1: reacher, 0: gripper); it acts with the chosen skill's mean action and is not
trained, so its log-probability, entropy and value are zero.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import jax.numpy as jnp
from omegaconf import OmegaConf

from hrl_mjx.agents.networks import Level
from hrl_mjx.config import TrainConfig


@dataclasses.dataclass(frozen=True)
class Skill:
  level: Level  # the flat run's worker
  cfg: TrainConfig
  params: Any  # {"params": worker params, "normalizer": observation statistics}


SAME_ENV = ("action_mode", "episode_length", "ctrl_dt", "sim_dt", "hand_step")  # what the skills observe and do
SKILL_ALPHA = {"reacher_run": 1.0, "gripper_run": 0.0}  # eq. 17: alpha = 1 is r_reacher alone


def check_skill_run(key: str, run_dir: str, env_cfg) -> None:
  """UsageError (from hrl_mjx.train) unless `run_dir` holds a flat run trained on its own sub-task
  reward (reacher_run: alpha = 1, gripper_run: alpha = 0) in an env that acts and observes as `env_cfg`."""
  from hrl_mjx.evaluate import check_run
  from hrl_mjx.train import UsageError, build_configs

  def refuse(why):
    raise UsageError(f"{key}={run_dir!r} is invalid: {why}")

  try:
    check_run(run_dir)
    saved, saved_env = build_configs(OmegaConf.load(os.path.join(run_dir, "config.yaml")))
  except UsageError as e:
    refuse(f"must be a run folder with config.yaml and checkpoints/latest ({e})")
  alpha = SKILL_ALPHA[key]
  if saved.mode != "flat" or saved.flat_reward != "blended" or saved.flat_alpha_schedule != "constant" \
      or saved.flat_alpha != alpha or saved.frozen_skills:
    refuse(f"must be a flat run on its own reward (experiment=klimek_{key.split('_')[0]}: mode=flat "
           f"flat_reward=blended flat_alpha={alpha})")
  for k in SAME_ENV:
    if getattr(saved_env, k) != getattr(env_cfg, k):
      refuse(f"its env.{k} is {getattr(saved_env, k)}, this run's is {getattr(env_cfg, k)} (they must match)")


def load_skill(run_dir: str) -> Skill:
  """The worker, config and latest params + normaliser of a flat run, on the host's default device."""
  from hrl_mjx.evaluate import load_run

  trainer, state, _ = load_run(run_dir, near_start=None)
  return Skill(trainer.worker, trainer.cfg, {"params": state.worker_params, "normalizer": state.normalizer})


def switch_worker(reacher: Skill, gripper: Skill) -> Level:
  """A worker that acts as `reacher` where alpha (the last input) is 1 and as `gripper` where it is 0."""
  from hrl_mjx.rollout import normalize, worker_input

  def act(skill: Skill, p, obs):
    alpha = jnp.full(obs.shape[:-1], skill.cfg.flat_alpha)
    x = worker_input(skill.cfg, normalize(skill.cfg, p["normalizer"], obs), alpha)
    return skill.level.mode(skill.level.dist(p["params"], x))

  def dist(params, x):
    obs, alpha = x[..., :-1], x[..., -1:]
    return jnp.where(alpha > 0.5, act(reacher, params["reacher"], obs), act(gripper, params["gripper"], obs))

  frozen = {"reacher": reacher.params, "gripper": gripper.params}
  zeros = lambda a: jnp.zeros(a.shape[:-1])  # noqa: E731
  return Level(init=lambda key: frozen, dist=dist, value=lambda p, x: zeros(x), sample=lambda key, a: a,
               mode=lambda a: a, log_prob=lambda a, d: zeros(a), entropy=zeros)
