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
  weights: jax.Array  # [T, B, K] the sub-task weights of this step's reward (after any bias), in env.subtask_names' order
  action: jax.Array
  log_prob: jax.Array
  reward: jax.Array
  termination: jax.Array
  done: jax.Array  # episode ended here (termination or time-out), or step masked
  mask: jax.Array  # 1 where the env was live
  info: dict  # per-step env metrics, for logging and evaluation

  @property
  def alpha(self) -> jax.Array:
    """The first sub-task's weight, [T, B]: eq. 17's alpha where there are two."""
    return self.weights[..., 0]


@struct.dataclass
class ManagerBatch:
  """Manager semi-MDP transitions, [W, B, ...]: one per window."""

  obs: jax.Array
  next_obs: jax.Array
  alpha: jax.Array  # the manager's raw action (what the log-prob is of): alpha (K = 2), weights [K] or an index
  log_prob: jax.Array
  reward: jax.Array  # manager reward summed over the window's live steps
  termination: jax.Array
  done: jax.Array


def tree_where(cond: jax.Array, x: Any, y: Any) -> Any:
  """Per-env select over batched pytrees: x where cond[b] else y."""
  def sel(a, b):
    return jnp.where(cond.reshape(cond.shape + (1,) * (a.ndim - cond.ndim)), a, b)
  return jax.tree.map(sel, x, y)


def worker_input(cfg: TrainConfig, obs_norm: jax.Array, weights: jax.Array) -> jax.Array:
  """The worker's input: the observation and what it is trained on, alpha (`weights` [...] or the two weights
  [..., 2], of which alpha is the first) or, over K > 2 sub-tasks, all K weights."""
  if not cfg.sees_alpha:
    return obs_norm
  w = weights[..., None] if weights.ndim < obs_norm.ndim else weights
  return jnp.concatenate([obs_norm, w[..., :1] if w.shape[-1] == 2 else w], axis=-1)


def input_weights(k: int) -> int:
  """How many weights the worker sees over k sub-tasks: alpha alone for two, else all k."""
  return 1 if k == 2 else k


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


def step_weights(cfg: TrainConfig, window: jax.Array, t: jax.Array, subtask: int | None = None) -> jax.Array:
  """The worker's sub-task weights at step t of its episode, [B, K]: the manager's (hierarchical), else flat
  mode's fixed or scheduled ones. For K = 2 these are (alpha, 1 - alpha) with alpha = flat_alpha, or falling
  from 1 to 0 over the episode; for K > 2 equal weights, or a schedule that hands the weight on from each
  sub-task to the next (one-hot at K evenly spaced steps, linear in between). `subtask`: the index of
  cfg.flat_subtask, whose reward alone a flat run is then trained on (weights one-hot)."""
  if cfg.hierarchical:
    return window
  k = window.shape[-1]
  if subtask is not None:
    return jnp.broadcast_to(jax.nn.one_hot(subtask, k), t.shape + (k,))
  progress = t.astype(jnp.float32) / cfg.episode_length
  if k == 2:
    alpha = 1.0 - progress if cfg.flat_alpha_schedule == "linear" else jnp.full(t.shape, cfg.flat_alpha)
    return rewards.alpha_to_weights(alpha)
  if cfg.flat_alpha_schedule == "linear":
    return jnp.maximum(1.0 - jnp.abs(progress[..., None] * (k - 1) - jnp.arange(k)), 0.0)
  return jnp.full(t.shape + (k,), 1.0 / k)


def manager_act(manager: Level, cfg: TrainConfig, params, normalizer, obs, t, key, deterministic, bias, k: int = 2):
  """The manager's decision at a window start over k sub-tasks: (its raw action, the action's log-prob, the
  weights [B, k] after the bias of section 4). The raw action is alpha for k = 2 (weights (alpha, 1 - alpha)),
  the weights themselves (Dirichlet) or a sub-task's index (categorical) for k > 2. bias: (b, N)."""
  dist = manager.dist(params, normalize(cfg, normalizer, obs))
  raw = _pick(deterministic, lambda: manager.mode(dist), lambda: manager.sample(key, dist))
  log_prob = manager.log_prob(raw, dist)
  if k == 2:
    weights = rewards.alpha_to_weights(rewards.biased_alpha(raw, t, bias[1], bias[0]))  # b = 0: alpha itself
  else:
    chosen = jax.nn.one_hot(raw, k) if jnp.issubdtype(raw.dtype, jnp.integer) else raw
    weights = rewards.biased_weights(chosen, t, bias[1], bias[0])
  return raw, log_prob, weights


def worker_act(worker: Level, cfg: TrainConfig, params, normalizer, obs, weights, key, deterministic):
  """The worker's action for raw observations `obs` and the step's sub-task weights: (action, log-prob)."""
  # Frozen skills normalise the observation with their own statistics.
  x = obs if cfg.frozen_skills else normalize(cfg, normalizer, obs)
  dist = worker.dist(params, worker_input(cfg, x, weights))
  action = _pick(deterministic, lambda: worker.mode(dist), lambda: worker.sample(key, dist))
  return action, worker.log_prob(action, dist)


def uses_subtasks(cfg: TrainConfig) -> bool:
  """Whether a run reads the env's sub-task rewards: the worker's or the manager's reward is eq. 17's blend."""
  return cfg.worker_reward == "blended" or cfg.manager_reward == "blended"


def blended_subtasks(env: Env, cfg: TrainConfig) -> tuple[str, ...] | None:
  """The sub-tasks that eq. 17 blends, by name, in the order the weights take them (for two, alpha weighs the
  first): `env.subtask_names`. None where the run reads no sub-task reward; ValueError where the env names
  fewer than two."""
  if not uses_subtasks(cfg):
    return None
  names = tuple(getattr(env, "subtask_names", ()))
  if len(names) < 2:
    raise ValueError(f"the env {type(env).__name__} names {len(names)} sub-tasks ({', '.join(names) or 'none'} in "
                     "env.subtask_names): a blended reward needs two or more (train it with mode=flat flat_reward=task)")
  return names


def num_subtasks(env: Env, cfg: TrainConfig) -> int:
  """K, the number of weights: the env's sub-tasks where the run blends them (a hierarchical run always does),
  else 2 (a flat run on the task reward, whose weights nothing reads)."""
  names = blended_subtasks(env, cfg)
  return len(names) if names else 2


def flat_subtask_index(env: Env, cfg: TrainConfig) -> int | None:
  """The index of cfg.flat_subtask in the env's sub-tasks (None where unset); ValueError naming the allowed."""
  if cfg.flat_subtask is None:
    return None
  names = blended_subtasks(env, cfg) or ()
  if cfg.flat_subtask not in names:
    raise ValueError(f"flat_subtask={cfg.flat_subtask!r} is invalid: must be one of {', '.join(names)}")
  return names.index(cfg.flat_subtask)


def blend(names: tuple[str, ...], weights: jax.Array, subtask_rewards: dict) -> jax.Array:
  """Eq. 17 over the named sub-tasks: alpha r_1 + (1 - alpha) r_2 for two, the dot product w . r for more."""
  if len(names) == 2:
    return rewards.blend_rewards(weights[..., 0], subtask_rewards[names[0]], subtask_rewards[names[1]])
  return rewards.blend_subtasks(weights, jnp.stack([subtask_rewards[n] for n in names], axis=-1))


def make_rollout(env: Env, cfg: TrainConfig, worker: Level, manager: Level | None):
  """rollout(worker_params, manager_params, normalizer, runner, key, deterministic, windows, ...)."""
  num_envs = cfg.envs
  names = blended_subtasks(env, cfg)
  k = num_subtasks(env, cfg)
  subtask = flat_subtask_index(env, cfg)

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
      r, window_weights = carry
      state, active = r.env_state, ~r.ended
      weights = step_weights(cfg, window_weights, r.t, subtask)
      alpha = weights[..., 0]
      action, log_prob = worker_act(worker, cfg, worker_params, normalizer, state.obs, weights, key, deterministic)
      nstate = tree_where(active, jax.vmap(env.step)(state, action), state)
      r_task = nstate.reward
      if names is not None:
        r_blend = blend(names, weights, nstate.info["subtask_rewards"])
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
        if nstate.pipeline_state.mocap_pos.shape[-2]:  # a target or other mocap body: drawn where it was
          info["mocap_pos"] = nstate.pipeline_state.mocap_pos
      batch = WorkerBatch(
          obs=state.obs, next_obs=nstate.obs, weights=weights, action=action, log_prob=log_prob,
          reward=live * (r_blend if cfg.worker_reward == "blended" else r_task),
          termination=termination.astype(jnp.float32), done=(done | ~active).astype(jnp.float32),
          mask=live, info=info)
      manager_reward = r_blend if cfg.manager_reward == "blended" else r_task
      return (r, window_weights), (batch, manager_reward * live)

    def window(r: Runner, key):
      k_reset, k_manager, k_steps = jax.random.split(key, 3)
      r = reset_ended(r, k_reset)
      obs = r.env_state.obs
      if cfg.hierarchical:
        raw, log_prob, weights = manager_act(manager, cfg, manager_params, normalizer, obs, r.t, k_manager,
                                             deterministic, (alpha_bias, bias_after), k)
      else:
        raw = log_prob = jnp.zeros(num_envs)
        weights = jnp.zeros((num_envs, k))
      (r, _), (wb, m_rewards) = jax.lax.scan(worker_step, (r, weights), jax.random.split(k_steps, cfg.tau))
      term = jnp.any(wb.termination > 0, axis=0).astype(jnp.float32)
      mb = ManagerBatch(obs=obs, next_obs=r.env_state.obs, alpha=raw, log_prob=log_prob,
                        reward=m_rewards.sum(0), termination=term, done=r.ended.astype(jnp.float32))
      return r, (wb, mb)

    runner, (wb, mb) = jax.lax.scan(window, runner, jax.random.split(key, windows))
    # [W, tau, B, ...] -> [W * tau, B, ...]
    wb = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), wb)
    return runner, wb, mb

  return rollout
