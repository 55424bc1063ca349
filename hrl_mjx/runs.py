"""Run folders: what one holds, checks of it, loading its trainer and checkpoint, its metrics CSV.

A run folder holds config.yaml (the resolved config), metrics.csv, tb/ and checkpoints/{latest,best}.
Klimek et al.'s frozen skills are run folders too: `frozen_worker` reads them into the worker Level
that the trainer takes.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import fcntl
import functools
import gc
import logging
import os
import shutil
import socket
import sys
import warnings

from omegaconf import DictConfig, OmegaConf

from hrl_mjx.cli import UsageError, build_configs, enable_compilation_cache
from hrl_mjx.config import is_number

CHECKPOINTS = ("latest", "best")
LOCK = ".lock"  # RunLock's file in a run folder
# overwrite=true keeps the run it replaces here, inside the run folder, until the new run's first checkpoint;
# the other two are that folder while it is moved or removed (what a kill then leaves: set_aside finishes it).
OLD_RUN = ".old_run"
_MOVING, _DROPPING = OLD_RUN + ".moving", OLD_RUN + ".dropping"
RUN_MARKERS = ("metrics.csv", "checkpoints", "config.yaml", OLD_RUN, _MOVING)  # a folder holding any holds a run
SAME_ENV = ("action_mode", "episode_length", "ctrl_dt", "sim_dt", "hand_step")  # what skills observe and do


def holds_run(path: str) -> bool:
  return os.path.isdir(path) and any(os.path.exists(os.path.join(path, m)) for m in RUN_MARKERS)


def read_config(run_dir: str, key: str = "run_dir"):
  """RUN_DIR/config.yaml, a mapping of keys; UsageError naming `key` where it is no YAML or no mapping."""
  try:
    cfg = OmegaConf.load(os.path.join(run_dir, "config.yaml"))
  except Exception as e:  # yaml's errors, a file that is no text, or one that cannot be read
    first = (str(e).strip().splitlines() or [""])[0][:120]
    why = f"its config.yaml is not readable YAML ({type(e).__name__}: {first})"
    raise UsageError(f"{key}={run_dir!r} is invalid: {why}") from None
  if not isinstance(cfg, DictConfig):
    raise UsageError(f"{key}={run_dir!r} is invalid: its config.yaml holds a list, not a mapping of keys")
  return cfg


def check_run(run_dir: str, checkpoint: str = "latest") -> None:
  """UsageError unless `run_dir` holds a run with the named checkpoint (latest | best) and a config.yaml that is a
  mapping; reads the folder's listing and config.yaml only."""
  if checkpoint not in CHECKPOINTS:
    raise UsageError(f"checkpoint={checkpoint!r} is invalid: must be one of {', '.join(CHECKPOINTS)}")
  if not _is_path(run_dir):
    why = "it is no path"
  elif not os.path.exists(run_dir):
    why = "it does not exist"
  elif not os.path.isdir(run_dir):
    why = "it is a file"
  elif not os.path.isfile(os.path.join(run_dir, "config.yaml")):
    why = "it holds no config.yaml"
  elif not os.path.isdir(os.path.join(run_dir, "checkpoints", checkpoint)):
    why = f"it holds no checkpoints/{checkpoint}"
  elif not _steps(os.path.join(run_dir, "checkpoints", checkpoint)):
    why = f"its checkpoints/{checkpoint} holds no checkpoint"
  else:
    read_config(run_dir)
    return
  raise UsageError(f"run_dir={run_dir!r} is invalid: must be a run folder with config.yaml and "
                   f"checkpoints/{checkpoint} ({why})")


def _is_path(value) -> bool:
  """A non-empty string that the file system takes as a path: no NUL byte, encodable."""
  if not isinstance(value, str) or not value or "\x00" in value:
    return False
  try:
    os.fsencode(value)
  except UnicodeEncodeError:
    return False
  return True


def _steps(folder: str) -> list[int]:
  """The steps of an orbax checkpoint folder: its numbered folders."""
  try:
    return sorted(int(d) for d in os.listdir(folder) if d.isdigit() and os.path.isdir(os.path.join(folder, d)))
  except OSError:
    return []


@contextlib.contextmanager
def _quiet():
  """absl's and asyncio's logs, warnings and unraisable-exception reports silenced: orbax and tensorstore report
  each damaged file they meet, the check says it once."""
  import absl.logging

  verbosity, asyncio_log, hook = absl.logging.get_verbosity(), logging.getLogger("asyncio"), sys.unraisablehook
  level = asyncio_log.level
  absl.logging.set_verbosity(absl.logging.FATAL)
  asyncio_log.setLevel(logging.CRITICAL)
  sys.unraisablehook = lambda unraisable: None
  try:
    with warnings.catch_warnings():
      warnings.simplefilter("ignore")
      yield
  finally:
    sys.unraisablehook = hook
    asyncio_log.setLevel(level)
    absl.logging.set_verbosity(verbosity)


def check_checkpoint(run_dir: str, checkpoint: str = "latest") -> None:
  """UsageError naming run_dir unless the run's checkpoint (latest | best) reads back whole: every array of it is
  read onto the host as numpy, so that truncated or missing files show before anything is built or compiled.
  Orbax opens the folder read-only: nothing is written."""
  import jax
  import numpy as np
  import orbax.checkpoint as ocp

  error = None
  with _quiet():
    step = mgr = None
    try:
      mgr = ocp.CheckpointManager(os.path.join(os.path.abspath(run_dir), "checkpoints", checkpoint),
                                  item_handlers=ocp.StandardCheckpointHandler(),
                                  options=ocp.CheckpointManagerOptions(read_only=True, create=False))
      step = mgr.latest_step()
      meta = mgr.item_metadata(step) if step is not None else None
      if meta is None:
        raise FileNotFoundError("no finished checkpoint with readable metadata")
      mgr.restore(step, args=ocp.args.StandardRestore(jax.tree.map(lambda m: np.zeros(m.shape, m.dtype), meta.tree)))
    except Exception as e:  # orbax and tensorstore raise several kinds for truncated, missing or foreign files
      first = (str(e).strip().splitlines() or [""])[0][:160]
      where = f"checkpoints/{checkpoint}" + (f"/{step}" if step is not None else "")
      error = f"run_dir={run_dir!r} is invalid: its {where} cannot be loaded ({type(e).__name__}: {first})"
    finally:
      if mgr is not None:
        mgr.close()
    if error:  # a failed read leaves asyncio tasks that report their errors when collected: collect them here
      gc.collect()
  if error:  # raised here, not in the except clause: the exception it names must be garbage by now
    raise UsageError(error)


def check_out_dir(key: str, path: str) -> None:
  """UsageError naming `key` unless `path` is a folder that can be written, or one that can be made: the nearest
  folder above it that exists can be written and each name below it fits the file system. Nothing is made."""
  def refuse(why):
    raise UsageError(f"{key}={path!r} is invalid: must be a folder that can be written or made ({why})")

  if not _is_path(path):
    refuse("it is no path")
  target = os.path.abspath(path)
  top, missing = target, []
  while not os.path.exists(top):
    top, name = os.path.split(top)
    missing.append(name)
  if not os.path.isdir(top):
    refuse("it is a file" if top == target else f"{top} is a file")
  if not os.access(top, os.W_OK | os.X_OK):
    refuse(f"{top} is read-only")
  limit = os.pathconf(top, "PC_NAME_MAX")
  if any(len(os.fsencode(name)) > limit for name in missing):
    refuse(f"a name in it is longer than {limit} bytes")


def saved_config(run_dir: str):
  """The run's config.yaml as (TrainConfig, task config, task name)."""
  cfg = read_config(run_dir)
  try:
    train_cfg, env_cfg = build_configs(cfg)
  except UsageError as e:
    raise UsageError(f"run_dir={run_dir!r} is invalid: its config.yaml says {e}") from None
  return train_cfg, env_cfg, cfg.get("task") or "grasp"


def pays_alpha(run_dir) -> bool:
  """Whether the run in `run_dir` is paid with a blend of the sub-task rewards, so that its alpha means
  something: every run but flat PPO on the task reward, which logs (and evaluates with) a stand-in 0.5."""
  cfg = read_config(run_dir) if os.path.isfile(os.path.join(run_dir, "config.yaml")) else {}
  return not (cfg.get("mode") == "flat" and cfg.get("flat_reward") == "task")


def check_run_dir(run_dir: str, resuming: bool, overwrite: bool) -> None:
  """UsageError unless a training can go into `run_dir`: a folder that can be written or made (not a file, nor
  below one, nor in a read-only folder, no name too long); one holding a run only with overwrite; for a resume,
  a writable folder with a checkpoint. Nothing is made."""
  key = "resume" if resuming else "run_dir"
  check_out_dir(key, run_dir)
  if resuming:
    latest = os.path.join(run_dir, "checkpoints", "latest")
    if not _steps(latest):
      old = os.path.isdir(os.path.join(run_dir, OLD_RUN))
      raise UsageError(f"resume={run_dir!r} is invalid: it holds no checkpoint" + (
          f" (an overwrite=true stopped before its first checkpoint: the run it replaces is in "
          f"{os.path.join(run_dir, OLD_RUN)})" if old else ""))
  elif holds_run(run_dir) and not overwrite:
    raise UsageError(f"run_dir={run_dir!r} already holds a run: pass resume={run_dir} to continue it, "
                     "overwrite=true to replace it, or another run_dir")


def check_resume(run_dir: str) -> None:
  """UsageError naming resume unless what a resume reads from `run_dir` reads back whole: config.yaml, metrics.csv
  and the latest checkpoint (read onto the host). Nothing is written."""
  read_config(run_dir, "resume")
  metrics_rows(run_dir)
  try:
    check_checkpoint(run_dir)
  except UsageError as e:  # check_checkpoint names run_dir, which a resume takes from resume
    raise UsageError(str(e).replace(f"run_dir={run_dir!r}", f"resume={run_dir!r}", 1)) from None


def metrics_rows(run_dir: str, key: str = "resume") -> tuple[list[str] | None, list[dict]]:
  """RUN_DIR/metrics.csv as (header, rows) for a resume to rewrite: (None, []) where it is missing or empty;
  UsageError naming `key` where it is no text, a row is ragged, a column comes twice, or a row's iteration is no
  integer or its episodes no number (the two a resume reads)."""
  path = os.path.join(run_dir, "metrics.csv")

  def refuse(why):
    raise UsageError(f"{key}={run_dir!r} is invalid: its metrics.csv {why}")

  if not os.path.exists(path):
    return None, []
  header, rows = None, []
  try:
    with open(path, newline="") as f:
      reader = csv.reader(f, strict=True)
      for cells in reader:
        if not cells:  # a blank line, which csv.DictReader skips too
          continue
        if header is None:
          header = cells
          twice = sorted({c for c in header if header.count(c) > 1})
          if twice:
            refuse(f"has the column {twice[0]!r} twice")
          continue
        if len(cells) != len(header):
          refuse(f"line {reader.line_num} has {len(cells)} fields, its header {len(header)}")
        rows.append(dict(zip(header, cells)))
  except UnicodeDecodeError:
    refuse("is not text")
  except (OSError, csv.Error) as e:
    refuse(f"cannot be read ({type(e).__name__}: {e})")
  for need, kind in (("iteration", int), ("episodes", float)):
    if rows and need not in header:
      refuse(f"has no column {need!r}")
    for i, row in enumerate(rows):
      try:
        kind(row[need])
      except ValueError:
        refuse(f"row {i + 1} has {need} {row[need]!r}, which is no {'integer' if kind is int else 'number'}")
  return header, rows


def _contents(run_dir: str) -> list[str]:
  """What a run folder holds but its lock and the run that an overwrite set aside."""
  return sorted(n for n in os.listdir(run_dir) if n not in (LOCK, OLD_RUN, _MOVING, _DROPPING))


def _remove(path: str) -> None:
  if os.path.isdir(path) and not os.path.islink(path):
    shutil.rmtree(path)
  elif os.path.lexists(path):
    os.remove(path)


def set_aside(run_dir: str) -> None:
  """overwrite=true: move everything in `run_dir` but its lock into RUN_DIR/.old_run, so that the new run starts in
  an empty folder. The old run is kept rather than deleted until the new run has its first checkpoint (drop_old_run):
  a new run that fails before then (a compile error, no memory, a non-finite loss, Ctrl-C twice) gets it back
  (put_back), and one killed before then leaves it in RUN_DIR/.old_run. Renames inside the folder: no copying,
  nothing written elsewhere, one file system. Call with the lock held.

  A set-aside a kill cut short is finished here: RUN_DIR/.old_run.moving and what lies beside it are the old run
  (put_back moves through it too); beside a whole .old_run lies what a new run wrote before it was killed."""
  old, moving = os.path.join(run_dir, OLD_RUN), os.path.join(run_dir, _MOVING)
  _remove(os.path.join(run_dir, _DROPPING))
  if os.path.isdir(old):
    for name in _contents(run_dir):
      _remove(os.path.join(run_dir, name))
    return
  os.makedirs(moving, exist_ok=True)
  for name in _contents(run_dir):
    os.rename(os.path.join(run_dir, name), os.path.join(moving, name))
  os.rename(moving, old)


def put_back(run_dir: str) -> None:
  """Undo set_aside: what the new run wrote goes, the old run comes back."""
  old, moving = os.path.join(run_dir, OLD_RUN), os.path.join(run_dir, _MOVING)
  for name in _contents(run_dir):
    _remove(os.path.join(run_dir, name))
  os.rename(old, moving)
  for name in os.listdir(moving):
    os.rename(os.path.join(moving, name), os.path.join(run_dir, name))
  os.rmdir(moving)


def drop_old_run(run_dir: str) -> None:
  """The run that set_aside kept goes (the new run has a checkpoint); renamed first, so that a kill mid-way leaves
  no part of it where set_aside would take it for the old run."""
  old, dropping = os.path.join(run_dir, OLD_RUN), os.path.join(run_dir, _DROPPING)
  if os.path.isdir(old):
    os.rename(old, dropping)
    shutil.rmtree(dropping)


class RunLock:
  """A training's exclusive hold on its run folder: fcntl.flock on RUN_DIR/.lock, as git's index.lock keeps a
  second writer out. The kernel drops the lock when the holder ends, however it ends (kill -9 included); the
  file names the holder (pid and host), so that a second training, resume or overwrite into the folder is
  refused with who holds it, and a lock whose holder is gone is taken over with a one-line note."""

  def __init__(self, run_dir: str):
    self.path = os.path.join(run_dir, LOCK)
    self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
      fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
      error = _in_use(run_dir, self._fd)
      os.close(self._fd)
      raise error from None
    left = os.read(self._fd, 200).decode(errors="replace").strip()
    if left:  # a holder that ended without releasing: killed, or its host went down
      print(f"note: took over the lock of {run_dir} from {left}, which is no longer running", file=sys.stderr)
    os.ftruncate(self._fd, 0)
    os.pwrite(self._fd, f"pid {os.getpid()} on {socket.gethostname()}".encode(), 0)

  def release(self) -> None:
    if self._fd is not None:
      os.unlink(self.path)  # under the lock: a clean end leaves no file behind
      os.close(self._fd)
      self._fd = None


def _in_use(run_dir: str, fd: int) -> UsageError:
  """The refusal of a run folder that a live training holds, naming the holder its lock file names."""
  holder = os.read(fd, 200).decode(errors="replace").strip() or "another process"
  return UsageError(f"run_dir={run_dir!r} is in use by {holder}: wait until it ends, or pass another run_dir")


def check_unlocked(run_dir: str) -> None:
  """UsageError if a live training holds `run_dir` (nothing is written: the lock is only probed)."""
  path = os.path.join(run_dir, LOCK)
  if not os.path.isfile(path):
    return
  fd = os.open(path, os.O_RDONLY)
  try:
    fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
  except BlockingIOError:
    raise _in_use(run_dir, fd) from None
  finally:
    os.close(fd)


# --- Klimek et al.'s frozen skills ------------------------------------------------------------------


def check_skill_run(key: str, run_dir: str, env_cfg) -> None:
  """UsageError unless `run_dir` holds a flat run trained on its own sub-task reward (reacher_run: alpha = 1,
  gripper_run: alpha = 0; an entry of skill_runs: flat_subtask set) in an env that acts and observes as
  `env_cfg`."""
  from hrl_mjx.skills import SKILL_ALPHA

  def refuse(why):
    raise UsageError(f"{key}={run_dir!r} is invalid: {why}")

  try:
    check_run(run_dir)
    saved, saved_env, _ = saved_config(run_dir)
  except UsageError as e:
    refuse(f"must be a run folder with config.yaml and checkpoints/latest ({e})")
  flat_blend = saved.mode == "flat" and saved.flat_reward == "blended" and not saved.frozen_skills
  if key in SKILL_ALPHA:
    alpha = SKILL_ALPHA[key]
    if not flat_blend or saved.flat_alpha_schedule != "constant" or saved.flat_alpha != alpha \
        or saved.flat_subtask is not None:
      refuse(f"must be a flat run on its own reward (experiment=klimek_{key.split('_')[0]}: mode=flat "
             f"flat_reward=blended flat_alpha={alpha})")
  elif not flat_blend or saved.flat_subtask is None:
    refuse("must be a flat run on its sub-task's reward alone (mode=flat flat_reward=blended flat_subtask=NAME)")
  for k in SAME_ENV:
    if getattr(saved_env, k) != getattr(env_cfg, k):
      refuse(f"its env.{k} is {getattr(saved_env, k)}, this run's is {getattr(env_cfg, k)} (they must match)")


def check_skills(train_cfg, env_cfg) -> None:
  """The skill runs of a Klimek run (none to check elsewhere): each a flat run on its own sub-task, and over K
  sub-tasks (skill_runs) one per sub-task, none twice."""
  if train_cfg.skill_runs is not None:
    for i, run_dir in enumerate(train_cfg.skill_runs):
      check_skill_run(f"skill_runs[{i}]", run_dir, env_cfg)
    subtasks = [saved_config(r)[0].flat_subtask for r in train_cfg.skill_runs]
    if len(set(subtasks)) != len(subtasks):
      raise UsageError(f"skill_runs={list(train_cfg.skill_runs)!r} is invalid: its runs are of the sub-tasks "
                       f"{', '.join(subtasks)}; each sub-task's skill must come once")
  elif train_cfg.frozen_skills:
    for key in ("reacher_run", "gripper_run"):
      check_skill_run(key, getattr(train_cfg, key), env_cfg)


def load_skill(run_dir: str):
  """The worker, config and latest params + normaliser of a flat run, on the host's default device."""
  from hrl_mjx.skills import Skill

  trainer, state, _ = load_run(run_dir, near_start=None)
  return Skill(trainer.worker, trainer.cfg, {"params": state.worker_params, "normalizer": state.normalizer})


def frozen_worker(train_cfg, subtask_names=None):
  """The worker Level of a Klimek run's skills (read from their folders), else None. `subtask_names`: the env's
  sub-tasks, which skill_runs must hold one skill each of, in their order (UsageError if not)."""
  if not train_cfg.frozen_skills:
    return None
  from hrl_mjx.skills import switch_worker

  skills = [load_skill(r) for r in train_cfg.skill_folders]
  if train_cfg.skill_runs is not None and subtask_names is not None:
    got = tuple(s.cfg.flat_subtask for s in skills)
    if got != tuple(subtask_names):
      raise UsageError(f"skill_runs={list(train_cfg.skill_runs)!r} is invalid: its runs are of the sub-tasks "
                       f"{', '.join(got)}; the task's are {', '.join(subtask_names)}, one run each in that order")
  return switch_worker(*skills)


# --- a run's trainer and checkpoint -----------------------------------------------------------------


def run_configs(run_dir: str, checkpoint: str = "latest", near_start: float | None = 0.0,
                env_overrides: dict | None = None):
  """(train_cfg, env_cfg) that load_run builds its trainer from (see there); UsageError naming a bad value.

  Nothing is compiled or loaded, so a caller can check every run before the first one is played.
  """
  return _run_configs(run_dir, checkpoint, near_start, env_overrides)[:2]


def _run_configs(run_dir, checkpoint, near_start, env_overrides):
  """run_configs and the run's task name."""
  check_run(run_dir, checkpoint)
  train_cfg, env_cfg, task_name = saved_config(run_dir)
  if near_start is not None and hasattr(env_cfg, "near_start"):  # a grasp-like task's start states
    if not is_number(near_start) or not 0.0 <= near_start <= 1.0:
      raise UsageError(f"near_start={near_start!r} is invalid: must be in [0, 1] or null (as in training)")
    env_cfg = dataclasses.replace(env_cfg, near_start=float(near_start), held_start=0.0)
  if env_overrides:
    try:
      env_cfg = dataclasses.replace(env_cfg, **env_overrides)
    except (TypeError, ValueError) as e:
      raise UsageError(f"env: {e}") from None
  return train_cfg, env_cfg, task_name


@functools.lru_cache(maxsize=8)
def _cached_trainer(make_env, env_cfg, train_cfg):
  from hrl_mjx.trainer import make_trainer

  return make_trainer(make_env(env_cfg), train_cfg)


def _trainer(make_env, env_cfg, train_cfg):
  """The trainer of these configs, one per process: evaluate() and render() called again on a run of the same
  configs reuse the traces of its jitted functions (tracing the episodes alone takes 10 s and more on CPU).
  Frozen skills are read from their run folders anew each time."""
  if train_cfg.frozen_skills:
    from hrl_mjx.trainer import make_trainer

    env = make_env(env_cfg)
    return make_trainer(env, train_cfg, worker=frozen_worker(train_cfg, getattr(env, "subtask_names", None)))
  return _cached_trainer(make_env, env_cfg, train_cfg)


def load_run(run_dir: str, checkpoint: str = "latest", near_start: float | None = 0.0, env_cls=None,
             env_overrides: dict | None = None):
  """(trainer, state, step): the run's trainer, rebuilt from its config.yaml, and its checkpoint.

  env_cls: the env class to build the trainer on (default: the run's task), e.g. a GraspEnv subclass that
  changes what the policy's actions do, to probe what a trained policy relies on.

  near_start: the env's share of episodes starting near the object, in the trainer's episodes
  (evaluate, render); 0 (default): the paper's home starts, whatever the run trained on; None: as trained.
  A number also turns off the held starts (env.held_start) the run may have trained with.

  env_overrides: task config fields to change from the run's (e.g. {"finger_damping": 20.0}), checked
  by the config itself; a field that changes the observation or action sizes cannot restore the run.
  """
  from hrl_mjx import tasks

  train_cfg, env_cfg, task_name = _run_configs(run_dir, checkpoint, near_start, env_overrides)

  import jax

  from hrl_mjx.checkpoint import Checkpointer

  enable_compilation_cache()
  trainer = _trainer(env_cls or tasks.get(task_name).make_env, env_cfg, train_cfg)
  ckpt = Checkpointer(run_dir)
  state, step = ckpt.restore(jax.eval_shape(trainer.init, jax.random.PRNGKey(train_cfg.seed)), which=checkpoint)
  ckpt.close()
  return trainer, state, step


# --- metrics.csv ------------------------------------------------------------------------------------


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
