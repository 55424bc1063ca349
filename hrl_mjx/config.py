"""TrainConfig: the frozen, validated settings of one training run, and its derived batch sizes.

The CLI's keys are its fields (hrl_mjx.cli builds Hydra's schema from them); `TrainConfig.from_dict` turns
a dict into this object and checks every value once, before anything is compiled.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping

MODES = ("hierarchical", "flat")
REWARDS = ("task", "blended")
SCHEDULES = ("constant", "linear")
MANAGER_ACTIONS = ("beta", "choice")
WORKER_MEANS = ("linear", "tanh")


def is_number(x) -> bool:
  """A real number as YAML gives it: an int or a float, not a bool (True is an int to Python)."""
  return isinstance(x, (int, float)) and not isinstance(x, bool)


def is_int(x) -> bool:
  """An integer as YAML gives it: an int, not a bool."""
  return isinstance(x, int) and not isinstance(x, bool)


class ConfigError(ValueError):
  """A config value that is out of range; the message names the key and what is allowed."""


@dataclasses.dataclass(frozen=True)
class TrainConfig:
  tau: int = 20  # worker steps per manager decision
  envs: int = 512  # parallel environments
  total_steps: int = 2_000_000  # environment steps to train for
  seed: int = 0
  mode: str = "hierarchical"  # hierarchical | flat
  alpha_bias: float = 0.0  # b of section 4; 0 turns the bias off
  bias_after: int = 100  # N of section 4, counted in env steps
  lr: float = 3e-4  # worker learning rate
  manager_lr: float = 3e-4
  lr_schedule: str = "constant"  # constant | linear: both levels' lr falls linearly to 0 over total_steps (CleanRL's anneal_lr)
  windows_per_iter: int = 4  # manager decisions per env per iteration (rollout = this * tau steps)
  gamma: float = 0.99  # worker discount
  manager_gamma: float | None = None  # manager discount per decision; None: gamma ** tau
  gae_lambda: float = 0.95
  clip_eps: float = 0.2
  vf_coef: float = 0.5
  ent_coef: float = 1e-3
  manager_ent_coef: float = 1e-3
  value_clip: float | None = None
  epochs: int = 4
  num_minibatches: int = 4
  max_grad_norm: float | None = None  # global gradient-norm clip per level; None: off (brax's default)
  normalize_obs: bool = True
  # Normalised observations are clipped to [-obs_clip, obs_clip] (SB3's VecNormalize: 10); None: off.
  # A feature that has barely moved (the object's height before the first lift) has a tiny std, so its
  # first real change would otherwise enter the networks tens of stds out (see obs_std_min).
  obs_clip: float | None = None
  # Floor of the normaliser's std (brax's running_statistics: 1e-6). Raise it (e.g. to 0.01, in the
  # observation's units: metres, radians) so that a feature that has barely moved so far (the object's
  # height: std 1.4 mm over 800k steps of grasping without lifting) does not turn its first real
  # change (a 5 cm lift: 35 std) into an input far outside what the networks were trained on.
  obs_std_min: float = 1e-6
  normalize_advantage: bool = True
  worker_hidden: tuple[int, ...] = (256, 256)
  manager_hidden: tuple[int, ...] = (64, 64)
  init_log_std: float = -1.0  # worker's initial log std of its Gaussian (action units: [-1, 1])
  log_std_min: float | None = None  # floor under the worker's log std (its entropy cannot collapse below it); None: off
  worker_mean: str = "linear"  # linear: the Gaussian's mean unbounded (CleanRL) | tanh: kept in [-1, 1]
  manager_reward: str = "task"  # task | blended: what the manager's semi-MDP reward sums
  manager_action: str = "beta"  # beta: alpha in (0, 1) | choice: alpha in {0, 1}, a hard pick of a sub-task
  # Klimek et al.'s baseline: run folders of two flat runs whose workers act, frozen, when alpha is 1
  # (reacher_run) and 0 (gripper_run). The worker is then not trained; only the manager learns.
  reacher_run: str | None = None
  gripper_run: str | None = None
  # The same over K sub-tasks: one flat run per sub-task, in the task's order (env.subtask_names), each trained on
  # its own sub-task's reward alone (mode=flat flat_reward=blended flat_subtask=NAME); the manager picks one.
  skill_runs: tuple[str, ...] | None = None
  worker_sees_alpha: bool = True  # append the current alpha to the worker's observation
  flat_reward: str = "task"  # flat mode: task (env reward) | blended (fixed or scheduled alpha)
  flat_alpha: float = 0.5  # flat mode, blended, constant schedule
  flat_alpha_schedule: str = "constant"  # constant | linear (alpha from 1 at t=0 to 0 at the end)
  flat_subtask: str | None = None  # flat mode, blended: train on this sub-task's reward alone (a skill of skill_runs)
  episode_length: int = 500
  log_every: int = 1  # iterations between metrics rows
  checkpoint_every: int = 10  # iterations between checkpoints

  @classmethod
  def from_dict(cls, values: Mapping[str, Any]) -> "TrainConfig":
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
      raise ConfigError(f"unknown key {unknown[0]!r}: allowed keys are {', '.join(sorted(known))}")
    values = dict(values)
    for key in ("worker_hidden", "manager_hidden", "skill_runs"):
      if values.get(key) is not None:
        if not isinstance(values[key], (list, tuple)):  # tuple() would take a string's characters, a dict's keys
          raise ConfigError(f"{key}={values[key]!r} is invalid: must be a list")
        values[key] = tuple(values[key])
    cfg = cls(**values)
    cfg.validate()
    return cfg

  def validate(self) -> None:
    def need(key, ok, allowed):
      if not ok:
        raise ConfigError(f"{key}={getattr(self, key)!r} is invalid: must be {allowed}")

    for key in ("tau", "envs", "seed", "total_steps", "windows_per_iter", "epochs", "num_minibatches",
                "episode_length", "bias_after", "log_every", "checkpoint_every"):
      need(key, is_int(getattr(self, key)), "an integer")
    for f in dataclasses.fields(self):  # inf and nan pass every range check below; the optimiser would not
      value = getattr(self, f.name)
      need(f.name, not is_number(value) or math.isfinite(value), "a finite number")
    need("seed", 0 <= self.seed < 2**63, "an integer in [0, 2**63 - 1] (what jax.random.PRNGKey takes)")
    need("log_every", self.log_every > 0, "an integer > 0")
    need("checkpoint_every", self.checkpoint_every > 0, "an integer > 0")
    need("tau", self.tau > 0, "an integer > 0")
    need("envs", self.envs > 0, "an integer > 0")
    need("total_steps", self.total_steps >= 0, "an integer >= 0")
    need("episode_length", self.episode_length > 0, "an integer > 0")
    need("tau", self.tau <= self.episode_length, f"<= episode_length ({self.episode_length})")
    need("tau", self.episode_length % self.tau == 0,
         f"a divisor of episode_length ({self.episode_length}) so that episodes end on decisions")
    need("mode", self.mode in MODES, f"one of {', '.join(MODES)}")
    need("manager_reward", self.manager_reward in REWARDS, f"one of {', '.join(REWARDS)}")
    need("flat_reward", self.flat_reward in REWARDS, f"one of {', '.join(REWARDS)}")
    need("manager_action", self.manager_action in MANAGER_ACTIONS, f"one of {', '.join(MANAGER_ACTIONS)}")
    for key in ("reacher_run", "gripper_run"):
      need(key, (self.reacher_run is None) == (self.gripper_run is None),
           "set together with " + ("gripper_run" if key == "reacher_run" else "reacher_run") + " or both null")
      if self.reacher_run is not None or self.gripper_run is not None:
        need(key, isinstance(getattr(self, key), str) and getattr(self, key) != "", "a run folder or null")
        need(key, self.hierarchical, "null in mode=flat (frozen skills need the manager)")
        need(key, self.manager_action == "choice", "null unless manager_action=choice (each skill acts alone)")
        need(key, self.alpha_bias == 0.0, "null unless alpha_bias=0 (a bias would override the manager's choice)")
    if self.skill_runs is not None:
      need("skill_runs", self.reacher_run is None and self.gripper_run is None,
           "null when reacher_run and gripper_run are set (two skills go by those keys)")
      need("skill_runs", len(self.skill_runs) >= 2 and all(isinstance(r, str) and r for r in self.skill_runs),
           "a list of two or more run folders, one per sub-task in the task's order, or null")
      need("skill_runs", self.hierarchical, "null in mode=flat (frozen skills need the manager)")
      need("skill_runs", self.manager_action == "choice", "null unless manager_action=choice (each skill acts alone)")
      need("skill_runs", self.alpha_bias == 0.0, "null unless alpha_bias=0 (a bias would override the manager's choice)")
    if self.flat_subtask is not None:
      need("flat_subtask", isinstance(self.flat_subtask, str) and self.flat_subtask != "", "a sub-task's name or null")
      need("flat_subtask", not self.hierarchical and self.flat_reward == "blended",
           "null unless mode=flat flat_reward=blended (a flat run on one sub-task's reward)")
    need("flat_alpha_schedule", self.flat_alpha_schedule in SCHEDULES, f"one of {', '.join(SCHEDULES)}")
    need("worker_mean", self.worker_mean in WORKER_MEANS, f"one of {', '.join(WORKER_MEANS)}")
    need("alpha_bias", 0.0 <= self.alpha_bias <= 1.0, "in [0, 1]")
    need("flat_alpha", 0.0 <= self.flat_alpha <= 1.0, "in [0, 1]")
    need("lr", self.lr > 0, "> 0")
    need("lr_schedule", self.lr_schedule in SCHEDULES, f"one of {', '.join(SCHEDULES)}")
    need("manager_lr", self.manager_lr > 0, "> 0")
    need("gamma", 0.0 <= self.gamma <= 1.0, "in [0, 1]")
    if self.manager_gamma is not None:
      need("manager_gamma", 0.0 <= self.manager_gamma <= 1.0, "in [0, 1] or null")
    need("gae_lambda", 0.0 <= self.gae_lambda <= 1.0, "in [0, 1]")
    need("clip_eps", self.clip_eps > 0, "> 0")
    need("windows_per_iter", self.windows_per_iter > 0, "an integer > 0")
    need("epochs", self.epochs > 0, "an integer > 0")
    need("num_minibatches", self.num_minibatches > 0, "an integer > 0")
    need("num_minibatches", (self.envs * self.windows_per_iter) % self.num_minibatches == 0,
         f"a divisor of envs * windows_per_iter = {self.envs * self.windows_per_iter} "
         "(the manager's batch per iteration)")
    if self.max_grad_norm is not None:
      need("max_grad_norm", self.max_grad_norm > 0, "> 0 or null")
    if self.value_clip is not None:  # jnp.clip(d, -c, c) with c < 0 pins every value to old_value + c
      need("value_clip", self.value_clip > 0, "> 0 or null")
    for key in ("worker_hidden", "manager_hidden"):  # a layer of no units fails only when the networks are built
      need(key, all(is_int(n) and n > 0 for n in getattr(self, key)), "a list of integers > 0 (the layers' widths)")
    if self.obs_clip is not None:
      need("obs_clip", is_number(self.obs_clip) and self.obs_clip > 0, "a number > 0 or null")
    need("obs_std_min", is_number(self.obs_std_min) and self.obs_std_min > 0, "a number > 0")
    need("init_log_std", is_number(self.init_log_std), "a number")
    if self.log_std_min is not None:
      need("log_std_min", is_number(self.log_std_min) and self.log_std_min <= self.init_log_std,
           f"a number <= init_log_std ({self.init_log_std}) or null")

  # --- derived sizes (never written back into the config) -----------------------------------

  @property
  def steps_per_iter(self) -> int:
    return self.envs * self.windows_per_iter * self.tau

  @property
  def num_iterations(self) -> int:
    return -(-self.total_steps // self.steps_per_iter)

  @property
  def manager_discount(self) -> float:
    return self.gamma**self.tau if self.manager_gamma is None else self.manager_gamma

  @property
  def hierarchical(self) -> bool:
    return self.mode == "hierarchical"

  @property
  def worker_reward(self) -> str:
    return "blended" if self.hierarchical else self.flat_reward

  @property
  def frozen_skills(self) -> bool:
    return self.reacher_run is not None or self.gripper_run is not None or self.skill_runs is not None

  @property
  def skill_folders(self) -> tuple[str, ...]:
    """The frozen skills' run folders, in the order of the sub-tasks they act for."""
    return (self.reacher_run, self.gripper_run) if self.skill_runs is None else self.skill_runs

  @property
  def sees_alpha(self) -> bool:
    # The frozen pair needs alpha to know which skill acts.
    return self.frozen_skills or (self.worker_sees_alpha and self.worker_reward == "blended")


@dataclasses.dataclass(frozen=True)
class LaunchConfig:
  """Where a run trains, not what it trains: the devices, and this process's place in a multi-host
  run. Resume takes it from the current command line, never from the saved run."""

  devices: int | None = None  # local devices per process: None all of them, N the first N
  coordinator_address: str | None = None  # host:port of process 0 (multi-host only)
  num_processes: int = 1  # processes (hosts) in the run
  process_id: int = 0  # this process, in [0, num_processes); 0 writes the run folder

  def validate(self) -> None:
    def need(key, ok, allowed):
      if not ok:
        raise ConfigError(f"{key}={getattr(self, key.rsplit('.', 1)[-1])!r} is invalid: must be {allowed}")

    need("devices", self.devices is None or (is_int(self.devices) and self.devices > 0), "null or an integer > 0")
    need("distributed.num_processes", is_int(self.num_processes) and self.num_processes > 0, "an integer > 0")
    need("distributed.process_id", is_int(self.process_id) and 0 <= self.process_id < self.num_processes,
         f"an integer in [0, num_processes - 1 = {self.num_processes - 1}]")
    if self.num_processes > 1:
      address = self.coordinator_address
      need("distributed.coordinator_address",
           isinstance(address, str) and address.rpartition(":")[0] != "" and address.rpartition(":")[2].isdigit(),
           "host:port of process 0 when num_processes > 1")
