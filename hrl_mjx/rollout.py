"""The lax.scan nest: one manager decision every tau steps, tau worker steps inside each window.

Decisions stay aligned across the batch: every env starts a window at the same step. An episode
that ends inside a window (a termination; time-outs fall on window ends because tau divides the
episode length) freezes that env, its remaining steps in the window are masked out of the losses,
and it is reset at the next window boundary.
"""

from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State
from brax.training.acme import running_statistics
from flax import struct

from hrl_mjx import rewards
from hrl_mjx.agents.networks import Level
from hrl_mjx.config import TrainConfig

EPISODE_FLAGS = ("reached", "grasped", "lifted")  # "ever during the episode" flags, if the env has them


@struct.dataclass
class Runner:
  """The batched env carry between iterations. All fields [B, ...]."""

  env_state: State
  t: jax.Array  # steps into the current episode
  ended: jax.Array  # the episode ended inside the current window: frozen until the next reset
  ep_task_return: jax.Array
  ep_blended_return: jax.Array
  ep_flags: jax.Array  # [B, len(EPISODE_FLAGS)] max over the episode so far
  ep_alpha_sum: jax.Array  # the worker's alpha (after any bias) summed over the episode so far
  ep_alpha_start: jax.Array  # the alpha of the episode's first step


@struct.dataclass
class WorkerBatch:
  """Worker transitions, [T, B, ...] with T = windows * tau. Observations are raw env obs."""

  obs: jax.Array
  next_obs: jax.Array  # the obs each step reached, before any reset (for time-out bootstrapping)
  alpha: jax.Array  # the weight used in this step's reward (after any bias)
  action: jax.Array
  log_prob: jax.Array
  reward: jax.Array
  termination: jax.Array
  done: jax.Array  # episode ended here (termination or time-out), or step masked
  mask: jax.Array  # 1 where the env was live
  info: dict  # per-step env metrics, for logging and evaluation


@struct.dataclass
class ManagerBatch:
  """Manager semi-MDP transitions, [W, B, ...]: one per window."""

  obs: jax.Array
  next_obs: jax.Array
  alpha: jax.Array  # raw Beta sample (what the log-prob is of)
  log_prob: jax.Array
  reward: jax.Array  # manager reward summed over the window's live steps
  termination: jax.Array
  done: jax.Array


def tree_where(cond: jax.Array, x: Any, y: Any) -> Any:
  """Per-env select over batched pytrees: x where cond[b] else y."""
  def sel(a, b):
    return jnp.where(cond.reshape(cond.shape + (1,) * (a.ndim - cond.ndim)), a, b)
  return jax.tree.map(sel, x, y)


def worker_input(cfg: TrainConfig, obs_norm: jax.Array, alpha: jax.Array) -> jax.Array:
  return jnp.concatenate([obs_norm, alpha[..., None]], axis=-1) if cfg.sees_alpha else obs_norm


def normalize(cfg: TrainConfig, normalizer, obs):
  return running_statistics.normalize(obs, normalizer, max_abs_value=cfg.obs_clip) if cfg.normalize_obs else obs


def init_runner(env: Env, cfg: TrainConfig, key: jax.Array) -> Runner:
  state = jax.vmap(env.reset)(jax.random.split(key, cfg.envs))
  zeros = jnp.zeros(cfg.envs)
  return Runner(state, jnp.zeros(cfg.envs, jnp.int32), jnp.zeros(cfg.envs, bool), zeros, zeros,
                jnp.zeros((cfg.envs, len(EPISODE_FLAGS))), zeros, zeros)


def _pick(deterministic, mode: Callable, sample: Callable):
  """mode() if deterministic else sample(). A Python bool traces one of them; a traced bool traces both and
  selects, so that deterministic and sampled episodes are one compiled program (hrl_mjx.evaluate)."""
  if isinstance(deterministic, bool):
    return mode() if deterministic else sample()
  return jnp.where(deterministic, mode(), sample())


def step_alpha(cfg: TrainConfig, alpha_window: jax.Array, t: jax.Array) -> jax.Array:
  """The worker's alpha at step t of its episode: the manager's (hierarchical), else flat mode's fixed or
  scheduled one."""
  if cfg.hierarchical:
    return alpha_window
  if cfg.flat_alpha_schedule == "linear":
    return 1.0 - t.astype(jnp.float32) / cfg.episode_length
  return jnp.full(t.shape, cfg.flat_alpha)


def manager_act(manager: Level, cfg: TrainConfig, params, normalizer, obs, t, key, deterministic, bias):
  """The manager's decision at a window start: (alpha_raw, its log-prob, alpha after the bias of section 4).
  bias: (b, N)."""
  dist = manager.dist(params, normalize(cfg, normalizer, obs))
  alpha_raw = _pick(deterministic, lambda: manager.mode(dist), lambda: manager.sample(key, dist))
  log_prob = manager.log_prob(alpha_raw, dist)
  alpha = rewards.biased_alpha(alpha_raw, t, bias[1], bias[0])  # b = 0: alpha itself
  return alpha_raw, log_prob, alpha


def worker_act(worker: Level, cfg: TrainConfig, params, normalizer, obs, alpha, key, deterministic):
  """The worker's action for raw observations `obs` and the step's alpha: (action, log-prob)."""
  # Frozen skills normalise the observation with their own statistics.
  x = obs if cfg.frozen_skills else normalize(cfg, normalizer, obs)
  dist = worker.dist(params, worker_input(cfg, x, alpha))
  action = _pick(deterministic, lambda: worker.mode(dist), lambda: worker.sample(key, dist))
  return action, worker.log_prob(action, dist)


def uses_subtasks(cfg: TrainConfig) -> bool:
  """Whether a run reads the env's sub-task rewards: the worker's or the manager's reward is eq. 17's blend."""
  return cfg.worker_reward == "blended" or cfg.manager_reward == "blended"


def blended_subtasks(env: Env, cfg: TrainConfig) -> tuple[str, str] | None:
  """The two sub-tasks that eq. 17 blends, by name (alpha weighs the first): `env.subtask_names`. None
  where the run reads no sub-task reward; ValueError where the env names other than two."""
  if not uses_subtasks(cfg):
    return None
  names = tuple(getattr(env, "subtask_names", ()))
  if len(names) != 2:
    raise ValueError(f"the env {type(env).__name__} names {len(names)} sub-tasks ({', '.join(names) or 'none'} in "
                     "env.subtask_names): a blended reward needs two (train it with mode=flat flat_reward=task)")
  return names


def make_rollout(env: Env, cfg: TrainConfig, worker: Level, manager: Level | None):
  """rollout(worker_params, manager_params, normalizer, runner, key, deterministic, windows, ...)."""
  num_envs = cfg.envs
  pair = blended_subtasks(env, cfg)

  def reset_ended(runner: Runner, key) -> Runner:
    def reset(r: Runner) -> Runner:
      fresh = jax.vmap(env.reset)(jax.random.split(key, num_envs))
      e = r.ended
      return Runner(tree_where(e, fresh, r.env_state), jnp.where(e, 0, r.t), jnp.zeros_like(e),
                    jnp.where(e, 0.0, r.ep_task_return), jnp.where(e, 0.0, r.ep_blended_return),
                    jnp.where(e[:, None], 0.0, r.ep_flags), jnp.where(e, 0.0, r.ep_alpha_sum), r.ep_alpha_start)
    # A reset costs kinematics and collision (GraspEnv._placed): run it only when some episode ended.
    return jax.lax.cond(jnp.any(runner.ended), reset, lambda r: r, runner)

  def rollout(worker_params, manager_params, normalizer, runner: Runner, key, deterministic=False,
              windows: int = cfg.windows_per_iter, record_physics: bool = False, bias=None):
    """deterministic: the policies' modes instead of draws; a Python bool, or a traced one (see _pick).
    record_physics adds info["qpos"], info["qvel"] (the state each step reached) for rendering.

    bias: (b, N) of section 4 as traced scalars (TrainState.alpha_bias, .bias_after), or None for the
    config's constants.
    """
    alpha_bias, bias_after = (cfg.alpha_bias, cfg.bias_after) if bias is None else bias

    def worker_step(carry, key):
      r, alpha_window = carry
      state, active = r.env_state, ~r.ended
      alpha = step_alpha(cfg, alpha_window, r.t)
      action, log_prob = worker_act(worker, cfg, worker_params, normalizer, state.obs, alpha, key, deterministic)
      nstate = tree_where(active, jax.vmap(env.step)(state, action), state)
      r_task = nstate.reward
      if pair is not None:
        sub = nstate.info["subtask_rewards"]
        r_blend = rewards.blend_rewards(alpha, sub[pair[0]], sub[pair[1]])
      else:
        r_blend = jnp.zeros_like(r_task)
      live = active.astype(jnp.float32)
      t = r.t + active.astype(jnp.int32)
      termination = (nstate.done > 0) & active
      done = termination | ((t >= cfg.episode_length) & active)
      flags = jnp.stack([nstate.metrics.get(k, jnp.zeros(num_envs)) for k in EPISODE_FLAGS], -1)
      r = Runner(nstate, t, r.ended | done, r.ep_task_return + live * r_task,
                 r.ep_blended_return + live * r_blend, jnp.maximum(r.ep_flags, flags * live[:, None]),
                 r.ep_alpha_sum + live * alpha, jnp.where(r.t == 0, alpha, r.ep_alpha_start))
      info = {k: nstate.metrics[k] for k in ("hand_object_dist", "finger_dist", "grasped", "success") if k in nstate.metrics}
      if "subtask_rewards" in nstate.info:
        info["subtask_rewards"] = nstate.info["subtask_rewards"]
      info |= {"episode_done": done, "ep_task_return": r.ep_task_return,
               "ep_blended_return": r.ep_blended_return, "ep_flags": r.ep_flags,
               # Per-episode alpha, read where episode_done: a window-aligned mean over whole episodes.
               "ep_alpha_mean": r.ep_alpha_sum / jnp.maximum(t, 1), "ep_alpha_start": r.ep_alpha_start}
      if record_physics:
        info |= {"qpos": nstate.pipeline_state.qpos, "qvel": nstate.pipeline_state.qvel}
      batch = WorkerBatch(
          obs=state.obs, next_obs=nstate.obs, alpha=alpha, action=action, log_prob=log_prob,
          reward=live * (r_blend if cfg.worker_reward == "blended" else r_task),
          termination=termination.astype(jnp.float32), done=(done | ~active).astype(jnp.float32),
          mask=live, info=info)
      manager_reward = r_blend if cfg.manager_reward == "blended" else r_task
      return (r, alpha_window), (batch, manager_reward * live)

    def window(r: Runner, key):
      k_reset, k_manager, k_steps = jax.random.split(key, 3)
      r = reset_ended(r, k_reset)
      obs = r.env_state.obs
      if cfg.hierarchical:
        alpha_raw, log_prob, alpha = manager_act(manager, cfg, manager_params, normalizer, obs, r.t, k_manager,
                                                 deterministic, (alpha_bias, bias_after))
      else:
        alpha_raw = log_prob = alpha = jnp.zeros(num_envs)
      (r, _), (wb, m_rewards) = jax.lax.scan(worker_step, (r, alpha), jax.random.split(k_steps, cfg.tau))
      term = jnp.any(wb.termination > 0, axis=0).astype(jnp.float32)
      mb = ManagerBatch(obs=obs, next_obs=r.env_state.obs, alpha=alpha_raw, log_prob=log_prob,
                        reward=m_rewards.sum(0), termination=term, done=r.ended.astype(jnp.float32))
      return r, (wb, mb)

    runner, (wb, mb) = jax.lax.scan(window, runner, jax.random.split(key, windows))
    # [W, tau, B, ...] -> [W * tau, B, ...]
    wb = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), wb)
    return runner, wb, mb

  return rollout
