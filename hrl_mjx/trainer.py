"""The hierarchical PPO/GAE trainer: one jit-compiled iteration = rollout + GAE + PPO for both levels.

`train(task, config, progress_fn) -> (make_policy, params, metrics)` trains in memory, as brax's agents
do; the CLI (hrl_mjx.train) calls it and adds run folders and checkpoints. `make_trainer(env, cfg)` gives
the pure functions underneath, over a named `TrainState`; its `train(key)` scans the iterations and is
pure enough to vmap over seeds.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any, Callable

import jax
import jax.numpy as jnp
import optax
from brax.envs.base import Env
from brax.training.acme import running_statistics
from flax import struct

from hrl_mjx import distributed, tasks
from hrl_mjx.agents import networks, ppo
from hrl_mjx.config import TrainConfig
from hrl_mjx.rollout import (EPISODE_FLAGS, ManagerBatch, Runner, WorkerBatch, blended_subtasks, flat_subtask_index,
                             init_runner, input_weights, make_rollout, manager_act, normalize, num_subtasks, step_weights,
                             worker_act, worker_input)


@struct.dataclass
class TrainState:
  """Everything a run needs to continue exactly: params, optimisers, normaliser, envs, RNG, counter."""

  worker_params: Any
  manager_params: Any
  worker_opt: Any
  manager_opt: Any
  normalizer: running_statistics.RunningStatisticsState
  runner: Runner
  key: jax.Array
  iteration: jax.Array
  # b and N of section 4 as data, not as constants of the program (like the learning rates in the
  # optimiser states): plain and biased runs at one tau compile to one program, which the persistent
  # cache then shares between them.
  alpha_bias: jax.Array
  bias_after: jax.Array


@dataclasses.dataclass(frozen=True)
class Trainer:
  cfg: TrainConfig
  env: Env
  worker: networks.Level
  manager: networks.Level | None
  init: Callable[[jax.Array], TrainState]
  iteration: Callable[[TrainState], tuple[TrainState, dict]]
  rollout: Callable
  evaluate: Callable  # (state, key, num_envs episodes in parallel, physics=False, sample=False) -> (WorkerBatch, ManagerBatch)
  train: Callable[[jax.Array], tuple[TrainState, dict]]  # init, then cfg.num_iterations iterations
  train_from: Callable[..., tuple[TrainState, dict]]  # (state, on_iteration=None, iterations=None): the iterations from a state
  start: Callable  # jitted key -> (worker params, manager params, runner, key): init's costly part, free of lr and bias


def _optimizer(cfg: TrainConfig, lr: float):
  # The learning rate lives in the optimiser state rather than in the compiled program, so runs that
  # differ only in lr share one compilation (and a sweep can vmap over it). lr_schedule=linear compiles
  # the run's update count into the program.
  parts = [optax.inject_hyperparams(optax.adam)(learning_rate=lr)]
  if cfg.max_grad_norm is not None:
    parts.insert(0, optax.clip_by_global_norm(cfg.max_grad_norm))
  if cfg.lr_schedule == "linear":  # scale each update by 1 - (updates so far) / (updates of the whole run)
    updates = cfg.num_iterations * cfg.epochs * cfg.num_minibatches
    parts.append(optax.scale_by_schedule(optax.linear_schedule(1.0, 0.0, updates)))
  return parts[0] if len(parts) == 1 else optax.chain(*parts)


def _ppo_update(level: networks.Level, tx, cfg: TrainConfig, ent_coef: float, params, opt_state, batch: dict, key,
                shard_minibatches=None):
  """PPO epochs over shuffled minibatches of a flat batch ([N, ...] arrays). Mean loss terms.

  `shard_minibatches` places each epoch's [M, N/M, ...] minibatches (hrl_mjx.distributed splits the
  N/M axis over the devices, so that each computes the gradient of its share)."""
  n = batch["mask"].shape[0]
  m = cfg.num_minibatches

  def loss_fn(p, mb):
    dist = level.dist(p, mb["obs"])
    terms = ppo.ppo_loss(
        level.log_prob(mb["action"], dist), mb["log_prob"], mb["advantage"], level.value(p, mb["obs"]),
        mb["value"], mb["return"], level.entropy(dist), mb["mask"],
        cfg.clip_eps, cfg.vf_coef, ent_coef, cfg.value_clip)
    return terms.total_loss, terms

  def minibatch_step(carry, mb):
    p, o = carry
    grads, terms = jax.grad(loss_fn, has_aux=True)(p, mb)
    updates, o = tx.update(grads, o, p)
    return (optax.apply_updates(p, updates), o), terms

  def epoch(carry, k):
    perm = jax.random.permutation(k, n)
    mbs = jax.tree.map(lambda x: x[perm].reshape((m, n // m) + x.shape[1:]), batch)
    if shard_minibatches is not None:
      mbs = shard_minibatches(mbs)
    return jax.lax.scan(minibatch_step, carry, mbs)

  (params, opt_state), terms = jax.lax.scan(epoch, (params, opt_state), jax.random.split(key, cfg.epochs))
  return params, opt_state, jax.tree.map(jnp.mean, terms)


def _flat(x):
  return x.reshape((-1,) + x.shape[2:])


def _level_batch(level, params, obs, next_obs, action, log_prob, reward, termination, done, mask, gamma, cfg):
  """GAE over [T, B] data, then flattened to [T*B, ...] for the PPO epochs."""
  value = level.value(params, obs)
  next_value = level.value(params, next_obs)
  adv, ret = ppo.compute_gae(reward, value, next_value, termination, done, gamma, cfg.gae_lambda)
  if cfg.normalize_advantage:
    adv = ppo.normalize_advantages(adv, mask)
  batch = {"obs": obs, "action": action, "log_prob": log_prob, "advantage": adv, "return": ret,
           "value": value, "mask": mask}
  return jax.tree.map(_flat, batch)


def _stats_terms(prefix, terms: ppo.LossTerms) -> dict:
  return {f"{prefix}_{k}": v for k, v in terms._asdict().items()}


def episode_metrics(wb: WorkerBatch, names: tuple[str, ...] | None = None) -> dict:
  """Means over the episodes that finished in this batch (NaN where none did); `names`: the sub-tasks the
  weights are of (env.subtask_names), whose weights are then logged as weight_<name>."""
  done = wb.info["episode_done"].astype(jnp.float32)
  count = done.sum()

  def mean(x):
    return jnp.where(count > 0, (x * done).sum() / jnp.maximum(count, 1.0), jnp.nan)

  out = {"episodes": count, "episode_return": mean(wb.info["ep_task_return"]),
         "episode_blended_return": mean(wb.info["ep_blended_return"])}
  if "success" in wb.info:
    out["success_rate"] = mean(wb.info["success"])  # success at the episode's last step: lifted and held
  for i, k in enumerate(EPISODE_FLAGS):
    out[f"{k}_rate"] = mean(wb.info["ep_flags"][..., i])
  # alpha per finished episode: unlike alpha_mean (over this iteration's steps), these do not depend on
  # where the iteration cuts the episodes.
  out |= {"episode_alpha_mean": mean(wb.info["ep_alpha_mean"]), "episode_alpha_start": mean(wb.info["ep_alpha_start"]),
          "episode_alpha_end": mean(wb.alpha)}
  if "hand_object_dist" in wb.info:
    out["hand_object_dist"] = ppo.masked_mean(wb.info["hand_object_dist"], wb.mask)
  # Each sub-task's reward by name, the mean over the iteration's live steps (whatever the worker was paid).
  out |= {f"subtask_{k}": ppo.masked_mean(v, wb.mask) for k, v in wb.info.get("subtask_rewards", {}).items()}
  # Each sub-task's weight by name, the mean over the iteration's live steps.
  out |= {f"weight_{k}": ppo.masked_mean(wb.weights[..., i], wb.mask) for i, k in enumerate(names or ())}
  return out


def make_trainer(env: Env, cfg: TrainConfig, shard_minibatches: Callable | None = None,
                 worker: networks.Level | None = None) -> Trainer:
  """`shard_minibatches`: see _ppo_update; None (one device) leaves the program as it is.

  `worker`: a frozen worker Level that acts and is not trained (Klimek et al.'s skills, which the app loads:
  hrl_mjx.skills); required where cfg.frozen_skills, refused elsewhere. None: a fresh worker network.
  """
  obs_size = env.observation_size
  names = blended_subtasks(env, cfg)
  k = num_subtasks(env, cfg)
  if cfg.frozen_skills != (worker is not None):
    raise ValueError("make_trainer: a frozen worker goes with reacher_run and gripper_run (or skill_runs) set, and only then "
                     f"(frozen_skills={cfg.frozen_skills}, worker given: {worker is not None})")
  if worker is None:
    worker = networks.make_worker(obs_size + cfg.sees_alpha * input_weights(k), env.action_size, cfg.worker_hidden, cfg.init_log_std,
                                  cfg.worker_mean, cfg.log_std_min)
  manager = networks.make_manager(obs_size, cfg.manager_hidden, cfg.manager_action, k) if cfg.hierarchical else None
  worker_tx = _optimizer(cfg, cfg.lr)
  manager_tx = _optimizer(cfg, cfg.manager_lr)
  rollout = make_rollout(env, cfg, worker, manager)

  @jax.jit
  def start(key):
    """init's costly part, the envs' first states (and fresh parameters): a program of its own that holds none
    of the learning rates or the bias, so that runs differing only in those (exp1 and exp2, an lr sweep)
    share it and its persistent cache entry when init is called outside jit (train.run does)."""
    k_env, k_w, k_m, key = jax.random.split(key, 4)
    return worker.init(k_w), manager.init(k_m) if manager else {}, init_runner(env, cfg, k_env), key

  def init(key) -> TrainState:
    """A fresh state. Called outside jit, only `start` is a compiled program of size; under jit, one program."""
    wp, mp, runner, key = start(key)
    normalizer = running_statistics.init_state(jax.ShapeDtypeStruct((obs_size,), jnp.float32))
    wo = optax.EmptyState() if cfg.frozen_skills else worker_tx.init(wp)
    state = TrainState(wp, mp, wo, manager_tx.init(mp) if manager else optax.EmptyState(),
                       normalizer, runner, key, jnp.zeros((), jnp.int32),
                       jnp.asarray(cfg.alpha_bias, jnp.float32), jnp.asarray(cfg.bias_after, jnp.int32))
    # No weak types: a restored checkpoint has none, and the iteration must compile to the same program
    # for a fresh and a resumed state (else every resume recompiles).
    return jax.tree.map(lambda x: jnp.asarray(x, jnp.asarray(x).dtype), state)

  def iteration(ts: TrainState):
    key, k_roll, k_w, k_m = jax.random.split(ts.key, 4)
    runner, wb, mb = rollout(ts.worker_params, ts.manager_params, ts.normalizer, ts.runner, k_roll,
                             bias=(ts.alpha_bias, ts.bias_after))
    normalizer = ts.normalizer
    metrics = episode_metrics(wb, names)
    if cfg.normalize_obs:
      # The largest |normalised observation| the policies saw in this rollout, before any obs_clip.
      seen = jnp.abs(running_statistics.normalize(wb.obs, normalizer)) * wb.mask[..., None]
      metrics["obs_abs_max"] = jnp.max(seen)
      normalizer = running_statistics.update(normalizer, wb.obs, weights=wb.mask, std_min_value=cfg.obs_std_min)
    norm = lambda x: normalize(cfg, normalizer, x)  # noqa: E731
    wp, wo = ts.worker_params, ts.worker_opt
    if not cfg.frozen_skills:
      w_batch = _level_batch(
          worker, wp, worker_input(cfg, norm(wb.obs), wb.weights),
          worker_input(cfg, norm(wb.next_obs), wb.weights), wb.action, wb.log_prob, wb.reward,
          wb.termination, wb.done, wb.mask, cfg.gamma, cfg)
      wp, wo, w_terms = _ppo_update(worker, worker_tx, cfg, cfg.ent_coef, wp, wo, w_batch, k_w, shard_minibatches)
      metrics |= _stats_terms("worker", w_terms)
    mp, mo = ts.manager_params, ts.manager_opt
    if manager is not None:
      m_batch = _level_batch(
          manager, mp, norm(mb.obs), norm(mb.next_obs), mb.alpha, mb.log_prob, mb.reward,
          mb.termination, mb.done, jnp.ones_like(mb.reward), cfg.manager_discount, cfg)
      mp, mo, m_terms = _ppo_update(manager, manager_tx, cfg, cfg.manager_ent_coef, mp, mo, m_batch, k_m, shard_minibatches)
      metrics |= _stats_terms("manager", m_terms)
      metrics |= {"manager_return": mb.reward.mean()}
    metrics |= {"alpha_mean": ppo.masked_mean(wb.alpha, wb.mask),
                "alpha_std": jnp.sqrt(ppo.masked_mean((wb.alpha - ppo.masked_mean(wb.alpha, wb.mask)) ** 2, wb.mask))}
    finite = jax.tree.map(lambda x: jnp.all(jnp.isfinite(x)), (wp, mp))
    metrics |= {"params_finite": jnp.all(jnp.stack(jax.tree.leaves(finite))).astype(jnp.float32)}
    new = ts.replace(worker_params=wp, manager_params=mp, worker_opt=wo, manager_opt=mo, normalizer=normalizer,
                     runner=runner, key=key, iteration=ts.iteration + 1)  # the bias fields carry over
    return new, metrics

  def evaluate(ts: TrainState, key, num_envs: int, physics: bool = False, sample: bool = False):
    """Deterministic episodes (policy means) from fresh resets: [episode_length, num_envs] batch.

    sample=True draws both levels' actions from their distributions instead, as training does. A traced bool
    (jit without sample in static_argnums) compiles one program for both kinds, the results unchanged.

    physics=True also returns the physics trajectory, info["qpos"] and info["qvel"] of the state
    each step reached, for rendering (hrl_mjx.render); training never records it.
    """
    ecfg = dataclasses.replace(cfg, envs=num_envs)
    erollout = make_rollout(env, ecfg, worker, manager)
    # Sampled actions get a key of their own (deterministic episodes keep the one key they always used).
    if isinstance(sample, bool):
      k_reset, k_act = jax.random.split(key) if sample else (key, key)
      deterministic = not sample
    else:
      k_reset, k_act = jnp.where(sample, jax.random.split(key), jnp.stack([key, key]))
      deterministic = jnp.logical_not(sample)
    runner = init_runner(env, ecfg, k_reset)
    _, wb, mb = erollout(ts.worker_params, ts.manager_params, ts.normalizer, runner, k_act,
                         deterministic=deterministic, windows=cfg.episode_length // cfg.tau, record_physics=physics,
                         bias=(ts.alpha_bias, ts.bias_after))
    return wb, mb

  def train_from(ts: TrainState, on_iteration: Callable[[jax.Array], None] | None = None, iterations: int | None = None):
    """`iterations` (default cfg.num_iterations) iterations in one scan: fewer train a run in chunks, each
    chunk continuing the state of the last (the learning-rate schedule still counts the whole run's updates).
    on_iteration(i), a host function, is called as iteration i of the chunk ends (jax.debug.callback; once
    per iteration also under vmap, where i is not batched): a progress bar for a long jitted run. JAX's
    persistent compilation cache keeps no program with a host callback, so each process compiles such a
    scan again; benchmarks/tau_sweep.py ticks between shorter scans instead."""
    length = cfg.num_iterations if iterations is None else iterations
    if on_iteration is None:
      return jax.lax.scan(lambda s, _: iteration(s), ts, None, length=length)

    def body(s, i):
      s, metrics = iteration(s)
      jax.debug.callback(on_iteration, i)
      return s, metrics
    return jax.lax.scan(body, ts, jnp.arange(length))

  def train(key):
    return train_from(init(key))

  return Trainer(cfg, env, worker, manager, init, iteration, rollout, evaluate, train, train_from, start)


# --- the in-memory API ----------------------------------------------------------------------------


class TrainingDiverged(RuntimeError):
  """A non-finite loss or parameter: training stops at that iteration."""


@struct.dataclass
class PolicyParams:
  """What acting needs (brax's `params`): both levels' parameters, the observation statistics and the bias
  (b, N) of section 4. Its fields are named as TrainState's, so either one plays episodes (Trainer.evaluate)."""

  worker_params: Any
  manager_params: Any
  normalizer: running_statistics.RunningStatisticsState
  alpha_bias: jax.Array
  bias_after: jax.Array


def policy_params(state: TrainState) -> PolicyParams:
  return PolicyParams(state.worker_params, state.manager_params, state.normalizer, state.alpha_bias, state.bias_after)


@struct.dataclass
class PolicyCarry:
  """What the hierarchical policy remembers between steps: the window's sub-task weights [B, K], steps since
  reset [B]."""

  weights: jax.Array
  t: jax.Array

  @property
  def alpha(self) -> jax.Array:
    """The first sub-task's weight [B]: eq. 17's alpha where there are two."""
    return self.weights[..., 0]


def policy_factory(trainer: Trainer) -> Callable:
  """make_policy(params, deterministic=True) -> policy(obs, key, carry=None) -> (action, carry).

  obs: [B, obs] raw observations (the policy normalises them). carry None starts every episode afresh; pass
  back the carry it returned, and None (or a fresh one) after a reset. The manager decides every tau steps
  of an episode (flat runs: the config's fixed or scheduled alpha), the worker acts every step.
  """
  cfg, worker, manager = trainer.cfg, trainer.worker, trainer.manager
  k = num_subtasks(trainer.env, cfg)
  subtask = flat_subtask_index(trainer.env, cfg)

  def make_policy(params, deterministic: bool = True):
    def policy(obs, key, carry: PolicyCarry | None = None):
      batch = obs.shape[:-1]
      if carry is None:
        carry = PolicyCarry(jnp.zeros(batch + (k,)), jnp.zeros(batch, jnp.int32))
      k_manager, k_worker = jax.random.split(key)
      weights = carry.weights
      if manager is not None:
        _, _, decided = manager_act(manager, cfg, params.manager_params, params.normalizer, obs, carry.t, k_manager,
                                    deterministic, (params.alpha_bias, params.bias_after), k)
        weights = jnp.where((carry.t % cfg.tau == 0)[..., None], decided, weights)
      weights = step_weights(cfg, weights, carry.t, subtask)
      action, _ = worker_act(worker, cfg, params.worker_params, params.normalizer, obs, weights, k_worker, deterministic)
      return action, PolicyCarry(weights, carry.t + 1)
    return policy
  return make_policy


def train_config(config: TrainConfig | dict | None, env) -> TrainConfig:
  """`config` as a checked TrainConfig: a TrainConfig as it is, or a dict of TrainConfig fields (defaults for
  the rest); episode_length from the env where it has one and the dict does not say."""
  if isinstance(config, TrainConfig):
    return config
  values = dict(config or {})
  if "episode_length" not in values and isinstance(getattr(env, "episode_length", None), int):
    values["episode_length"] = env.episode_length
  return TrainConfig.from_dict(values)


def train(task, config: TrainConfig | dict | None = None, progress_fn: Callable[[int, dict], None] | None = None, *,
          devices: list | None = None, worker: networks.Level | None = None,
          start_fn: Callable[[TrainState], TrainState] | None = None,
          iteration_fn: Callable[[TrainState, dict], bool] | None = None):
  """Train in memory: returns (make_policy, params, metrics), as brax's `ppo.train`.

  task: a registered task name (hrl_mjx.tasks.names()), "pkg.module:Attr", or a brax Env.
  config: a TrainConfig, or a dict of its fields. progress_fn(env_steps, row) is called with every logged row
  (every config.log_every iterations and the last); metrics is the list of those rows (host floats).
  make_policy(params, deterministic=True) gives the acting policy (see policy_factory).

  devices: the devices to split the envs over (default: all local devices). worker: a frozen worker (see
  make_trainer). start_fn(state) -> state runs once before the first iteration (the CLI restores a checkpoint
  there); iteration_fn(state, row) after each iteration, True stops training (the CLI checkpoints there).
  Raises TrainingDiverged at a non-finite loss or parameter.
  """
  env = tasks.load(task) if isinstance(task, str) else task
  cfg = train_config(config, env)
  devices = distributed.select_devices(None) if devices is None else devices
  distributed.check_batch(cfg, len(devices))
  dp = distributed.data_parallel(lambda shard: make_trainer(env, cfg, shard, worker), devices)
  state = dp.init(jax.random.PRNGKey(cfg.seed))
  if start_fn is not None:
    state = start_fn(state)
  per_iter, rows, episodes = cfg.steps_per_iter, [], 0.0
  last = time.perf_counter()
  for it in range(int(state.iteration), cfg.num_iterations):
    state, metrics = dp.iteration(state)
    metrics = jax.device_get(metrics)
    now = time.perf_counter()
    elapsed, last = now - last, now
    episodes += float(metrics["episodes"])
    row = {"iteration": it + 1, "env_steps": (it + 1) * per_iter, "episodes": episodes,
           "sps": per_iter / elapsed, "wall_s": elapsed}
    row |= {k: float(v) for k, v in metrics.items() if k != "episodes"}
    bad = [k for k in row if k.endswith("_loss") and not math.isfinite(row[k])]
    bad += ["parameters"] if row["params_finite"] != 1.0 else []
    if bad:
      raise TrainingDiverged(f"non-finite {bad[0]} at iteration {it + 1}: training stopped")
    if (it + 1) % cfg.log_every == 0 or it + 1 == cfg.num_iterations:
      rows.append(row)
      if progress_fn is not None:
        progress_fn(row["env_steps"], row)
    if iteration_fn is not None and iteration_fn(state, row):
      break
  return policy_factory(dp.trainer), policy_params(state), rows


def play(env, config: TrainConfig, params, episodes: int, key: jax.Array, *, sample: bool = False,
         physics: bool = False, worker: networks.Level | None = None):
  """`episodes` evaluation episodes of the policy of `params` from fresh resets, in parallel: the
  (WorkerBatch, ManagerBatch) of Trainer.evaluate ([episode_length, episodes] and [windows, episodes])."""
  trainer = make_trainer(env, config, worker=worker)
  return jax.jit(trainer.evaluate, static_argnums=(2, 3, 4))(params, key, episodes, physics, sample)
