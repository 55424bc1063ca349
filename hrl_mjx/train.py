"""Hydra entry point: `python -m hrl_mjx.train tau=20 envs=512`.

The host loop only logs (CSV, TensorBoard, progress bar) and checkpoints; each iteration is one
jit-compiled call. `run(cfg)` is the same as a Python API for notebooks.
"""

from __future__ import annotations

import csv
import math
import os
import signal
import sys
import threading
import time
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import InterpolationResolutionError

CONFIG_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "configs")
# Where a resumed run lives: the resumed folder, else run_dir (used by hydra.run.dir).
OmegaConf.register_new_resolver("hrl_run_dir", lambda resume, run_dir: resume or run_dir, replace=True)


def _required(key: str, what: str):
  """${hrl_required:KEY,WHAT} in a preset: a value the command line must give (yaml's ??? would not
  override the default of config.yaml)."""
  raise UsageError(f"{key} is required: pass {key}=<{what}>")


OmegaConf.register_new_resolver("hrl_required", _required, replace=True)

TRAIN_KEYS = ("tau", "envs", "total_steps", "seed", "mode", "alpha_bias", "bias_after", "lr", "manager_lr",
              "manager_reward", "manager_action", "reacher_run", "gripper_run", "worker_sees_alpha", "flat_reward", "flat_alpha", "flat_alpha_schedule",
              "log_every", "checkpoint_every")
RUN_KEYS = ("run_dir", "resume", "overwrite")
LAUNCH_KEYS = ("devices", "distributed")  # where to train; resume takes them from the current command
RUN_MARKERS = ("metrics.csv", "checkpoints", "config.yaml")  # a folder holding any of these holds a run


def enable_compilation_cache() -> None:
  """JAX's persistent compilation cache: a second run of the same shapes skips most compiling."""
  import jax

  path = os.environ.get("HRL_MJX_JAX_CACHE", os.path.expanduser("~/.cache/hrl_mjx/jax"))
  jax.config.update("jax_compilation_cache_dir", path)
  jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
  jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)


class TrainingDiverged(RuntimeError):
  """A non-finite loss or parameter; main() prints it as one line and exits with code 3."""


class _StopOnSignal:
  """SIGINT/SIGTERM ask the loop to finish the current iteration, checkpoint and stop; a second
  signal interrupts at once."""

  def __init__(self):
    self.signum = 0
    self._old = {}
    if threading.current_thread() is threading.main_thread():
      for sig in (signal.SIGINT, signal.SIGTERM):
        self._old[sig] = signal.signal(sig, self._handle)

  def _handle(self, signum, frame):
    if self.signum:
      raise KeyboardInterrupt
    self.signum = signum

  def restore(self):
    for sig, handler in self._old.items():
      signal.signal(sig, handler)
    self._old = {}


class UsageError(ValueError):
  """Bad input found before any compilation; main() prints it as one line and exits with code 2."""


def build_configs(cfg: DictConfig):
  """(TrainConfig, GraspConfig) from a composed config; UsageError naming the offending key."""
  from hrl_mjx.config import ConfigError, TrainConfig
  from hrl_mjx.envs.grasp import GraspConfig

  try:
    raw = OmegaConf.to_container(cfg, resolve=True)
  except InterpolationResolutionError as e:  # ${hrl_required:...} names a value the command line must give
    inner = e
    while inner is not None and not isinstance(inner, UsageError):
      inner = inner.__cause__ or inner.__context__
    if inner is None:
      raise
    raise inner from None
  unknown = sorted(set(raw) - set(TRAIN_KEYS) - set(RUN_KEYS) - set(LAUNCH_KEYS) - {"env", "algo", "experiment"})
  if unknown:
    raise UsageError(f"unknown key {unknown[0]!r}: allowed top-level keys are "
                     f"{', '.join(sorted(TRAIN_KEYS + RUN_KEYS + LAUNCH_KEYS + ('env', 'algo')))}")
  env_values = dict(raw["env"])
  for key in ("object_x", "object_y", "home_hand"):
    if key in env_values:
      env_values[key] = tuple(env_values[key])
  try:
    env_cfg = GraspConfig(**env_values)
  except TypeError as e:
    raise UsageError(f"env: {e}") from None
  except ValueError as e:
    raise UsageError(str(e)) from None
  values = {k: raw[k] for k in TRAIN_KEYS} | dict(raw["algo"]) | {"episode_length": env_cfg.episode_length}
  try:
    train_cfg = TrainConfig.from_dict(values)
  except ConfigError as e:
    raise UsageError(str(e)) from None
  if train_cfg.frozen_skills:
    from hrl_mjx.skills import check_skill_run

    for key in ("reacher_run", "gripper_run"):
      check_skill_run(key, getattr(train_cfg, key), env_cfg)
  build_launch(cfg)
  return train_cfg, env_cfg


def build_launch(cfg: DictConfig):
  """LaunchConfig (devices, multi-host settings) of a composed config; UsageError naming the key.
  Run folders of older versions lack the keys: one process, all its devices."""
  from hrl_mjx.config import ConfigError, LaunchConfig

  dist = OmegaConf.to_container(cfg.distributed, resolve=True) if cfg.get("distributed") is not None else {}
  unknown = sorted(set(dist) - {"coordinator_address", "num_processes", "process_id"})
  if unknown:
    raise UsageError(f"unknown key 'distributed.{unknown[0]}': allowed are coordinator_address, num_processes, process_id")
  launch = LaunchConfig(devices=cfg.get("devices"), **dist)
  try:
    launch.validate()
  except ConfigError as e:
    raise UsageError(str(e)) from None
  return launch


def join_devices(launch, train_cfg) -> list:
  """Join the other processes (multi-host), then the devices to train on, checked against the batch
  sizes; UsageError before anything is compiled. Imports jax."""
  from hrl_mjx import distributed
  from hrl_mjx.config import ConfigError

  distributed.initialize(launch)
  try:
    devices = distributed.select_devices(launch.devices)
    distributed.check_batch(train_cfg, len(devices))
  except ConfigError as e:
    raise UsageError(str(e)) from None
  return devices


def holds_run(path: str) -> bool:
  return os.path.isdir(path) and any(os.path.exists(os.path.join(path, m)) for m in RUN_MARKERS)


def resolve_resume(cfg: DictConfig, overrides: list[str]) -> DictConfig:
  """The saved config of the run to resume, with total_steps taken from the command line if given."""
  folder = cfg.resume
  if not os.path.isfile(os.path.join(folder, "config.yaml")):
    raise UsageError(f"resume={folder!r} is invalid: must be a run folder holding config.yaml and checkpoints")
  saved = OmegaConf.load(os.path.join(folder, "config.yaml"))
  changed = {o.split("=", 1)[0].lstrip("+") for o in overrides} - {"resume"}
  changed = {k for k in changed if k.split(".", 1)[0] not in LAUNCH_KEYS}
  allowed = {"total_steps", "log_every", "checkpoint_every"}
  if changed - allowed:
    raise UsageError(f"{sorted(changed - allowed)[0]} cannot change on resume: allowed are "
                     f"{', '.join(sorted(allowed | set(LAUNCH_KEYS)))}")
  for key in changed:
    saved[key] = cfg[key]
  for key in LAUNCH_KEYS:  # the same run may continue on other devices or hosts
    saved[key] = cfg.get(key)
  saved.resume = folder
  saved.run_dir = folder
  return saved


def check_run_dir(run_dir: str, resuming: bool, overwrite: bool) -> None:
  if resuming:
    latest = os.path.join(run_dir, "checkpoints", "latest")
    if not os.path.isdir(latest) or not any(d.isdigit() for d in os.listdir(latest)):
      raise UsageError(f"resume={run_dir!r} is invalid: it holds no checkpoint")
  elif holds_run(run_dir) and not overwrite:
    raise UsageError(f"run_dir={run_dir!r} already holds a run: pass resume={run_dir} to continue it, "
                     "overwrite=true to train into it anyway, or another run_dir")


def widen_csv(path: str, fields: list[str] | None, row: dict) -> list[str]:
  """The header for `row`: `fields` and then row's keys that it lacks, written to `path` with the rows it
  holds (blank in the new columns). A fresh run writes its header; a run resumed by a version that logs
  more metrics gains their columns from there on instead of dropping them."""
  old = []
  if fields is not None:
    with open(path) as f:
      old = list(csv.DictReader(f))
  fields = (fields or []) + [k for k in row if k not in (fields or [])]
  rewrite_csv(path, fields, old)
  return fields


def rewrite_csv(path: str, fields: list[str] | None, rows: list[dict]) -> None:
  """`path` holding the header `fields` and `rows` (an empty file for no fields), replaced atomically:
  a kill mid-write leaves the old file whole."""
  with open(path + ".tmp", "w", newline="") as f:
    if fields:
      w = csv.DictWriter(f, fieldnames=fields)
      w.writeheader()
      w.writerows(rows)
  os.replace(path + ".tmp", path)


def run(cfg: DictConfig | dict, run_dir: str | None = None, progress: bool = True) -> tuple[str, list[dict[str, Any]]]:
  """Train as configured; returns the run folder and the metrics rows written this call.

  `cfg` is a composed config (see configs/config.yaml; `hrl_mjx.train.compose(...)` builds one).
  """
  cfg = cfg if isinstance(cfg, DictConfig) else OmegaConf.create(cfg)
  train_cfg, env_cfg = build_configs(cfg)
  launch = build_launch(cfg)
  run_dir = run_dir or cfg.run_dir
  resuming = bool(cfg.get("resume"))
  primary = launch.process_id == 0  # only process 0 reads and writes the run folder
  if primary:
    check_run_dir(run_dir, resuming, cfg.get("overwrite", False))

  # Heavy imports only after the input is known to be good.
  import jax

  enable_compilation_cache()
  devices = join_devices(launch, train_cfg)
  import numpy as np
  from tensorboardX import SummaryWriter
  from tqdm.auto import tqdm

  from hrl_mjx import distributed
  from hrl_mjx.checkpoint import Checkpointer
  from hrl_mjx.envs import GraspEnv

  with distributed.local_devices_first():
    env = GraspEnv(env_cfg)
  dp = distributed.data_parallel(env, train_cfg, devices)  # one device: plain jit, as ever
  state = dp.init(jax.random.PRNGKey(train_cfg.seed))
  if primary:
    os.makedirs(run_dir, exist_ok=True)
  ckpt = Checkpointer(run_dir)
  if resuming:
    state, _ = ckpt.restore(state)  # before anything is written: a damaged checkpoint changes nothing
  if primary:
    for key in ("reacher_run", "gripper_run"):  # absolute: resume and evaluate may run elsewhere
      if cfg.get(key):
        cfg[key] = os.path.abspath(cfg[key])
    OmegaConf.save(cfg, os.path.join(run_dir, "config.yaml"), resolve=True)
  iteration = dp.iteration
  start = int(state.iteration)
  total = train_cfg.num_iterations
  per_iter = train_cfg.steps_per_iter

  csv_path = os.path.join(run_dir, "metrics.csv")
  writer = SummaryWriter(os.path.join(run_dir, "tb")) if primary else None
  rows, fields, episodes = [], None, 0.0
  if primary and resuming and os.path.exists(csv_path):
    with open(csv_path) as f:
      kept = [r for r in csv.DictReader(f) if int(r["iteration"]) <= start]
    fields = list(kept[0]) if kept else None
    rewrite_csv(csv_path, fields, kept)  # drop rows logged after the checkpoint
    episodes = float(kept[-1]["episodes"]) if kept else 0.0
  if resuming:
    episodes = float(distributed.broadcast(np.asarray(episodes), primary))  # process 0 read the CSV

  stop = _StopOnSignal()
  bar = tqdm(total=total * per_iter, initial=start * per_iter, unit="step", unit_scale=True,
             disable=not (progress and primary), dynamic_ncols=True, desc=f"{train_cfg.mode} tau={train_cfg.tau}")
  last = time.perf_counter()
  last_ret = last_alpha = math.nan  # the progress bar's return and alpha: the latest finished episodes'
  compile_s = None
  saved_at = start if resuming else None
  try:
    for it in range(start, total):
      state, metrics = iteration(state)
      metrics = jax.device_get(metrics)
      now = time.perf_counter()
      elapsed, last = now - last, now
      if compile_s is None:
        compile_s = elapsed
      episodes += float(metrics["episodes"])
      row = {"iteration": it + 1, "env_steps": (it + 1) * per_iter, "episodes": episodes,
             "sps": per_iter / elapsed, "wall_s": elapsed}
      row |= {k: float(v) for k, v in metrics.items() if k != "episodes"}
      bad = [k for k in row if k.endswith("_loss") and not math.isfinite(row[k])]
      bad += ["parameters"] if row["params_finite"] != 1.0 else []
      kept_msg = f"the last good checkpoint (iteration {saved_at}) is kept" if saved_at else "no checkpoint was written yet"
      if bad:
        raise TrainingDiverged(f"non-finite {bad[0]} at iteration {it + 1}: training stopped; {kept_msg} in {run_dir}")
      if (it + 1) % train_cfg.log_every == 0 or it + 1 == total:
        if primary:
          if fields is None or not set(row) <= set(fields):
            fields = widen_csv(csv_path, fields, row)
          with open(csv_path, "a", newline="") as f:
            csv.DictWriter(f, fieldnames=fields, extrasaction="ignore").writerow(row)
          for k, v in row.items():
            if k != "iteration" and np.isfinite(v):
              writer.add_scalar(k, v, row["env_steps"])
        rows.append(row)
      stopping = distributed.any_process(stop.signum)  # a signal to any process stops them all
      if (it + 1) % train_cfg.checkpoint_every == 0 or it + 1 == total or stopping:
        differ = distributed.replicas_differ(state)  # None for one process
        if differ:
          raise TrainingDiverged(f"the processes' copies of state{differ} differ at iteration {it + 1}: "
                                 f"training stopped; {kept_msg} in {run_dir}")
        ckpt.save(it + 1, state, row)
        saved_at = it + 1
      bar.update(per_iter)
      # Episodes end only every episode_length / unroll iterations: between them, show the last return.
      last_ret = row["episode_return"] if math.isfinite(row["episode_return"]) else last_ret
      last_alpha = row["episode_alpha_mean"] if math.isfinite(row["episode_alpha_mean"]) else last_alpha
      bar.set_postfix(sps=f"{row['sps']:,.0f}", ret=f"{last_ret:.2f}",
                      alpha=f"{last_alpha:.2f}", refresh=False)
      if stopping:
        bar.close()
        if primary:
          how = f"signal {stop.signum}" if stop.signum else "a signal to another process"
          print(f"stopped by {how} after iteration {it + 1}: checkpoint written; "
                f"continue with: python -m hrl_mjx.train resume={run_dir}", file=sys.stderr)
        break
  finally:
    stop.restore()
    bar.close()
    if writer is not None:
      writer.close()
    ckpt.close()
  if compile_s is not None and progress and primary:
    print(f"run folder: {run_dir}  (first iteration incl. compile: {compile_s:.1f} s)")
  return run_dir, rows


def compose(overrides: list[str] | None = None) -> DictConfig:
  """The composed training config for the given command-line style overrides (for notebooks)."""
  from hydra import compose as hydra_compose
  from hydra import initialize_config_dir

  with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
    cfg = hydra_compose("config", overrides=list(overrides or []), return_hydra_config=False)
  return cfg


def check_override_keys(argv: list[str]) -> None:
  """Refuse a mistyped key on the command line with one line and exit code 2, before Hydra would
  print its own multi-line error: every `key=value` must name a key of the default config."""
  base = compose()
  groups = {"env", "algo", "experiment"}
  for arg in argv:
    if arg.startswith("-") or "=" not in arg:
      continue
    key = arg.split("=", 1)[0]
    if key.startswith(("+", "~", "hydra")) or key in groups:
      continue
    if OmegaConf.select(base, key, default=_MISSING) is _MISSING:
      parent = key.rsplit(".", 1)[0] if "." in key else None
      node = OmegaConf.select(base, parent) if parent else base
      allowed = ", ".join(sorted(str(k) for k in node)) if isinstance(node, DictConfig) else "none"
      print(f"error: unknown key {key!r}: allowed keys{' of ' + parent if parent else ''} are {allowed}", file=sys.stderr)
      sys.exit(2)


_MISSING = object()


@hydra.main(config_path=CONFIG_DIR, config_name="config", version_base=None)
def main(cfg: DictConfig) -> None:
  from hydra.core.hydra_config import HydraConfig

  from hrl_mjx.checkpoint import CheckpointError

  hc = HydraConfig.get()
  try:
    if cfg.resume:
      _mute_background_threads()
      cfg = resolve_resume(cfg, list(hc.overrides.task))
    run(cfg, run_dir=hc.runtime.output_dir)
  except (UsageError, CheckpointError) as e:
    _fail(e, 2)
  except TrainingDiverged as e:
    _fail(e, 3)


class _MainThreadOnly:
  """A stderr that drops what other threads write (see _mute_background_threads)."""

  def __init__(self, stream):
    self._stream = stream

  def write(self, text):
    return self._stream.write(text) if threading.current_thread() is threading.main_thread() else len(text)

  def __getattr__(self, name):
    return getattr(self._stream, name)


def _mute_background_threads() -> None:
  """When an orbax restore fails, tensorstore's asyncio threads may print 'Event loop is closed'
  tracebacks of their own; a resuming CLI keeps stderr for the main thread's one-line errors."""
  sys.stderr = _MainThreadOnly(sys.stderr)


def _fail(error: Exception, code: int) -> None:
  """One line on stderr, then exit at once: orbax's and tensorstore's background threads can print
  tracebacks while the interpreter tears down after a failed restore."""
  print(f"error: {error}", file=sys.stderr, flush=True)
  sys.stdout.flush()
  os._exit(code)


def prevalidate(argv: list[str]) -> None:
  """Check the whole command line before Hydra starts (Hydra creates the run folder first thing):
  a bad value exits with one line and code 2 and leaves nothing on disk. A multirun's values are
  checked per job, inside main()."""
  check_override_keys(argv)
  if any(a in ("-m", "--multirun") for a in argv):
    return
  overrides = [a for a in argv if "=" in a and not a.startswith(("-", "hydra"))]
  try:
    cfg = compose(overrides)
    if cfg.resume:
      cfg = resolve_resume(cfg, overrides)
    train_cfg, _ = build_configs(cfg)
    launch = build_launch(cfg)
    if launch.process_id == 0:  # the other processes leave the run folder to process 0
      check_run_dir(cfg.run_dir, bool(cfg.resume), cfg.overwrite)
    join_devices(launch, train_cfg)  # the device count is known only now; nothing is compiled yet
  except UsageError as e:
    _fail(e, 2)
  except Exception as e:  # Hydra's and OmegaConf's own errors: an unknown group option, bad syntax
    text = str(e).strip() or str(e.__cause__ or "").strip() or type(e).__name__  # Hydra may wrap an empty one
    _fail(UsageError(text.splitlines()[0]), 2)


if __name__ == "__main__":
  prevalidate(sys.argv[1:])
  main()
