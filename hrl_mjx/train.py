"""`python -m hrl_mjx.train tau=20 envs=512`: the training CLI, a thin caller of hrl_mjx.trainer.train.

It adds what the in-memory API leaves out: the run folder (config.yaml, metrics.csv, TensorBoard events,
orbax checkpoints), resume, signals and the progress bar. `run(cfg)` is the same from Python.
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

from hrl_mjx.cli import (CONFIG_DIR, LAUNCH_KEYS, TRAIN_KEYS, UsageError, build_configs, build_launch,  # noqa: F401
                         check_logger, check_mujoco_gl, compose, enable_compilation_cache, fail, multirun_jobs,
                         mute_other_threads, one_line, register_configs, syntax_error, unknown_override,
                         with_task_option)
from hrl_mjx.runs import (RunLock, check_out_dir, check_resume, check_run_dir, check_skills,  # noqa: F401
                          check_unlocked, holds_run, read_config, rewrite_csv, widen_csv)

# About how long the first compile of a training iteration takes (the persistent compilation cache makes a
# later run of the same shapes start in seconds).
FIRST_COMPILE = {"cpu": "1-4 minutes on a 2-core CPU", "gpu": "30-90 s on an H100"}

register_configs()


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


def resolve_resume(cfg: DictConfig, overrides: list[str]) -> DictConfig:
  """The saved config of the run to resume, with total_steps taken from the command line if given."""
  folder = cfg.resume
  if not os.path.isfile(os.path.join(folder, "config.yaml")):
    raise UsageError(f"resume={folder!r} is invalid: must be a run folder holding config.yaml and checkpoints")
  saved = read_config(folder, "resume")
  try:  # the saved values alone, so that a bad one is not blamed on the command line
    build_configs(saved)
  except UsageError as e:
    raise UsageError(f"resume={folder!r} is invalid: its config.yaml says {e}") from None
  changed = {o.split("=", 1)[0].lstrip("+") for o in overrides} - {"resume"}
  changed = {k for k in changed if k.split(".", 1)[0] not in LAUNCH_KEYS}
  allowed = {"total_steps", "log_every", "checkpoint_every", "logger", "wandb_project"}  # none changes what is computed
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


def run(cfg: DictConfig | dict, run_dir: str | None = None, progress: bool = True) -> tuple[str, list[dict[str, Any]]]:
  """Train as configured; returns the run folder and the metrics rows written this call.

  `cfg` is a composed config (`hrl_mjx.train.compose(...)` builds one).
  """
  cfg = cfg if isinstance(cfg, DictConfig) else OmegaConf.create(cfg)
  train_cfg, env_cfg = build_configs(cfg)
  check_skills(train_cfg, env_cfg)
  logger = check_logger(cfg)
  launch = build_launch(cfg)
  run_dir = run_dir or cfg.run_dir
  resuming = bool(cfg.get("resume"))
  overwrite = cfg.get("overwrite", False)
  primary = launch.process_id == 0  # only process 0 reads and writes the run folder
  if primary:
    check_run_dir(run_dir, resuming, overwrite)
    check_unlocked(run_dir)

  # Heavy imports (jax, in join_devices) only after the input is known to be good.
  enable_compilation_cache()
  devices = join_devices(launch, train_cfg)
  if primary and resuming:  # all that the resume reads, before anything is written; after join_devices, as
    check_resume(run_dir)   # reading the checkpoint starts JAX's backend, which jax.distributed must precede
  lock, fresh, replace = None, False, False
  try:
    if primary:  # held from here to the end: a second training into the folder is refused
      fresh = not os.path.isdir(run_dir) or not os.listdir(run_dir)
      try:
        os.makedirs(run_dir, exist_ok=True)
        lock = RunLock(run_dir)
      except OSError as e:  # checked above; a folder that changed since (or a full disk) still is one line
        raise UsageError(f"run_dir={run_dir!r} is invalid: {e.strerror or e}") from None
      check_run_dir(run_dir, resuming, overwrite)  # again: a training may have ended in it meanwhile
      replace = not resuming and overwrite and holds_run(run_dir)
    return _train(cfg, train_cfg, env_cfg, logger, run_dir, resuming, primary, devices, progress, replace)
  finally:
    if lock is not None:
      lock.release()
    if fresh and os.path.isdir(run_dir) and not os.listdir(run_dir):
      os.rmdir(run_dir)  # nothing was written (bad input found late, a failed compile): no half-made folder


def _train(cfg, train_cfg, env_cfg, logger, run_dir, resuming, primary, devices, progress, replace):
  """run()'s training, its run folder locked. `replace`: the folder holds a run that this one replaces (overwrite)."""
  import jax
  import numpy as np
  from tensorboardX import SummaryWriter
  from tqdm.auto import tqdm

  from hrl_mjx import distributed, runs, tasks, trainer
  from hrl_mjx.checkpoint import Checkpointer

  from hrl_mjx.rollout import flat_subtask_index

  with distributed.local_devices_first():
    env = tasks.get(cfg.get("task") or "grasp").make_env(env_cfg)
  try:
    flat_subtask_index(env, train_cfg)  # a name only the env knows: checked before anything compiles
  except ValueError as e:
    raise UsageError(str(e)) from None
  worker = runs.frozen_worker(train_cfg, getattr(env, "subtask_names", None))
  total, per_iter = train_cfg.num_iterations, train_cfg.steps_per_iter
  csv_path = os.path.join(run_dir, "metrics.csv")
  ckpt = writer = bar = wandb_run = None
  stop = _StopOnSignal()
  log = {"fields": None, "episodes": 0.0, "saved_at": None, "last_ret": math.nan, "last_alpha": math.nan,
         "compile_s": None, "start": 0, "t0": 0.0, "old_run": False}

  def start(state):
    """The run folder, and the checkpoint of a resume, before the first iteration."""
    nonlocal ckpt, writer, wandb_run
    if primary:
      os.makedirs(run_dir, exist_ok=True)
      if replace:  # every check has passed: the old run goes aside (runs.set_aside says why not away)
        runs.set_aside(run_dir)
        log["old_run"] = True
    ckpt = Checkpointer(run_dir)
    if resuming:
      state, _ = ckpt.restore(state)  # before anything is written: a damaged checkpoint changes nothing
      log["saved_at"] = int(state.iteration)
      if primary:
        runs.drop_old_run(run_dir)  # an overwrite killed between its first checkpoint and dropping the old run
    log["start"] = int(state.iteration)
    if primary:
      for key in ("reacher_run", "gripper_run"):  # absolute: resume and evaluate may run elsewhere
        if cfg.get(key):
          cfg[key] = os.path.abspath(cfg[key])
      if cfg.get("skill_runs"):
        cfg.skill_runs = [os.path.abspath(r) for r in cfg.skill_runs]
      OmegaConf.save(cfg, os.path.join(run_dir, "config.yaml"), resolve=True)
      writer = SummaryWriter(os.path.join(run_dir, "tb"))
      if logger == "wandb":
        import wandb

        wandb_run = wandb.init(project=cfg.get("wandb_project") or "hrl_mjx", dir=run_dir,
                               name=os.path.basename(os.path.abspath(run_dir)),
                               config=OmegaConf.to_container(cfg, resolve=True))
    if primary and resuming and os.path.exists(csv_path):
      header, rows = runs.metrics_rows(run_dir)  # checked by check_resume before anything was written
      kept = [r for r in rows if int(r["iteration"]) <= log["start"]]
      log["fields"] = header if kept else None
      rewrite_csv(csv_path, log["fields"], kept)  # drop rows logged after the checkpoint
      log["episodes"] = float(kept[-1]["episodes"]) if kept else 0.0
    if resuming:
      log["episodes"] = float(distributed.broadcast(np.asarray(log["episodes"]), primary))  # process 0 read the CSV
    if progress and primary and log["start"] < total:
      platform = jax.devices()[0].platform
      print(f"compiling the training iteration (a first compile takes about {FIRST_COMPILE.get(platform, 'minutes')}; "
            "later runs of the same shapes load it from the compilation cache) ...", flush=True)
    log["t0"] = time.perf_counter()
    return state

  def write_row(step, row):
    row["episodes"] += log["episodes"]  # the CSV counts the episodes of the whole run, resumes included
    if not primary:
      return
    if log["fields"] is None or not set(row) <= set(log["fields"]):
      log["fields"] = widen_csv(csv_path, log["fields"], row)
    with open(csv_path, "a", newline="") as f:
      csv.DictWriter(f, fieldnames=log["fields"], extrasaction="ignore").writerow(row)
    for k, v in row.items():
      if k != "iteration" and np.isfinite(v):
        writer.add_scalar(k, v, step)
    if wandb_run is not None:
      wandb_run.log({k: v for k, v in row.items() if k != "env_steps"}, step=step)

  def after_iteration(state, row):
    """Checkpoints, the progress bar and signals; True stops training."""
    nonlocal bar
    it = row["iteration"]
    if log["compile_s"] is None:  # the bar starts after the first iteration: its ETA leaves the compile out
      log["compile_s"] = time.perf_counter() - log["t0"]
      bar = tqdm(total=total * per_iter, initial=(it - 1) * per_iter, unit="step", unit_scale=True,
                 disable=not (progress and primary), dynamic_ncols=True, desc=f"{train_cfg.mode} tau={train_cfg.tau}")
    stopping = distributed.any_process(stop.signum)  # a signal to any process stops them all
    if it % train_cfg.checkpoint_every == 0 or it == total or stopping:
      differ = distributed.replicas_differ(state)  # None for one process
      if differ:
        raise trainer.TrainingDiverged(f"the processes' copies of state{differ} differ at iteration {it}: "
                                       "training stopped")
      ckpt.save(it, state, row)
      log["saved_at"] = it
      if log["old_run"]:  # the new run can be resumed on its own now
        runs.drop_old_run(run_dir)
        log["old_run"] = False
    bar.update(per_iter)
    # Episodes end only every episode_length / unroll iterations: between them, show the last return.
    log["last_ret"] = row["episode_return"] if math.isfinite(row["episode_return"]) else log["last_ret"]
    log["last_alpha"] = row["episode_alpha_mean"] if math.isfinite(row["episode_alpha_mean"]) else log["last_alpha"]
    bar.set_postfix(sps=f"{row['sps']:,.0f}", ret=f"{log['last_ret']:.2f}", alpha=f"{log['last_alpha']:.2f}",
                    refresh=False)
    if stopping:
      bar.close()
      if primary:
        how = f"signal {stop.signum}" if stop.signum else "a signal to another process"
        print(f"stopped by {how} after iteration {it}: checkpoint written; "
              f"continue with: python -m hrl_mjx.train resume={run_dir}", file=sys.stderr)
    return bool(stopping)

  finished = False
  try:
    _, _, rows = trainer.train(env, train_cfg, write_row, devices=devices, worker=worker, start_fn=start,
                               iteration_fn=after_iteration)
    finished = True
  except trainer.TrainingDiverged as e:
    saved = log["saved_at"]
    kept = f"the last good checkpoint (iteration {saved}) is kept" if saved else "no checkpoint was written yet"
    back = "; the run it was to replace is put back" if log["old_run"] else ""
    raise trainer.TrainingDiverged(f"{e}; {kept} in {run_dir}{back}") from None
  finally:
    stop.restore()
    if bar is not None:
      bar.close()
    if writer is not None:
      writer.close()
    if wandb_run is not None:
      wandb_run.finish()
    if ckpt is not None:
      ckpt.close()
    if log["old_run"] and finished:  # no checkpoint, as a run of no iterations writes none: it replaces the old run
      runs.drop_old_run(run_dir)
    elif log["old_run"]:  # a run that failed before its first checkpoint replaces nothing
      runs.put_back(run_dir)
  if log["compile_s"] is not None and progress and primary:
    print(f"run folder: {run_dir}  (first iteration incl. compile: {log['compile_s']:.1f} s)\n"
          f"TensorBoard: tensorboard --logdir {os.path.join(run_dir, 'tb')}")
  return run_dir, rows


def check_override_keys(argv: list[str]) -> None:
  """Refuse a mistyped key on the command line with one line and exit code 2, before Hydra would
  print its own multi-line error: every `key=value` must name a key of the composed config."""
  try:
    base = compose(with_task_option([a for a in argv if a.startswith("task=")]))
  except UsageError as e:
    fail(e, 2)
  error = unknown_override(base, argv)
  if error:
    fail(error, 2)


@hydra.main(config_path=CONFIG_DIR, config_name="config", version_base=None)
def main(cfg: DictConfig) -> None:
  from hydra.core.hydra_config import HydraConfig

  from hrl_mjx.checkpoint import CheckpointError
  from hrl_mjx.trainer import TrainingDiverged

  hc = HydraConfig.get()
  try:
    if cfg.resume:
      mute_other_threads()  # a damaged checkpoint's read leaves tensorstore's threads printing
      cfg = resolve_resume(cfg, list(hc.overrides.task))
    run(cfg, run_dir=hc.runtime.output_dir)
  except (UsageError, CheckpointError) as e:
    fail(e, 2)
  except TrainingDiverged as e:
    fail(e, 3)


def prevalidate(argv: list[str]) -> None:
  """Check the whole command line before Hydra starts (Hydra creates the run folder first thing):
  a bad value exits with one line and code 2 and leaves nothing on disk; each job of a multirun is
  checked before the first starts. What a resume reads from its folder is checked in run()."""
  overrides = [a for a in argv if "=" in a and not a.startswith(("-", "hydra"))]
  try:
    check_mujoco_gl()  # MuJoCo reads MUJOCO_GL once, when the env first imports it
    error = syntax_error(overrides)
    if error:
      raise UsageError(error)
  except UsageError as e:
    fail(e, 2)
  check_override_keys(argv)
  if any(a in ("-m", "--multirun") for a in argv):
    try:
      for i, job in enumerate(multirun_jobs(overrides)):  # every job's values, before the first job starts
        try:
          cfg = compose(job)
          train_cfg, env_cfg = build_configs(cfg)
          check_skills(train_cfg, env_cfg)
          check_logger(cfg)
          check_out_dir("run_dir", cfg.run_dir)  # the sweep's folder: its jobs' folders go inside
        except UsageError as e:
          raise UsageError(f"{e} (multirun job {i}: {' '.join(a for a in job if a not in overrides)})") from None
    except UsageError as e:
      fail(e, 2)
    except Exception as e:  # Hydra's own: bad sweep syntax
      fail(one_line(e), 2)
    return
  try:
    cfg = compose(overrides)
    if cfg.resume:
      cfg = resolve_resume(cfg, overrides)
    train_cfg, env_cfg = build_configs(cfg)
    check_skills(train_cfg, env_cfg)
    check_logger(cfg)
    launch = build_launch(cfg)
    if launch.process_id == 0:  # the other processes leave the run folder to process 0
      check_run_dir(cfg.run_dir, bool(cfg.resume), cfg.overwrite)
      check_unlocked(cfg.run_dir)
    join_devices(launch, train_cfg)  # the device count is known only now; nothing is compiled yet
  except UsageError as e:
    fail(e, 2)
  except Exception as e:  # Hydra's and OmegaConf's own errors: an unknown group option, bad syntax
    fail(one_line(e), 2)


if __name__ == "__main__":
  prevalidate(sys.argv[1:])
  sys.argv[1:] = with_task_option(sys.argv[1:])  # task=NAME picks the env group's option of that task
  register_configs()  # a pkg.module:Attr task was imported just now
  main()
