"""The app's config layer: Hydra structured configs built from the dataclasses, composition and checks.

Every default lives in one dataclass: TrainConfig (top-level and algo.* keys), the task's own config
(env.*, hrl_mjx.tasks), RunKeys below (where a run goes). They are registered with Hydra's ConfigStore,
so the YAML under hrl_mjx/configs/ holds only the defaults list, the presets and Hydra's settings, and
OmegaConf checks each value's type against the dataclass (a bool takes true/false, yes/no, on/off).
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import sys
import threading
import typing
from typing import Any, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import InterpolationResolutionError, MissingMandatoryValue, OmegaConfBaseException

from hrl_mjx import tasks
from hrl_mjx.config import ConfigError, LaunchConfig, TrainConfig, is_int, is_number

CONFIG_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "configs")  # shipped inside the package
DEFAULT_TASK = "grasp"
# TrainConfig's fields at the top level of the config; the rest (but episode_length, the task's) under algo.
TRAIN_KEYS = ("tau", "envs", "total_steps", "seed", "mode", "alpha_bias", "bias_after", "lr", "manager_lr",
              "manager_reward", "manager_action", "reacher_run", "gripper_run", "skill_runs", "worker_sees_alpha",
              "flat_reward", "flat_alpha", "flat_alpha_schedule", "flat_subtask", "log_every", "checkpoint_every")
ALGO_KEYS = tuple(f.name for f in dataclasses.fields(TrainConfig) if f.name not in TRAIN_KEYS + ("episode_length",))
RUN_KEYS = ("task", "run_dir", "resume", "overwrite", "logger", "wandb_project")
LOGGERS = ("tensorboard", "wandb")
LAUNCH_KEYS = ("devices", "distributed")  # where to train; resume takes them from the current command
GROUPS = ("env", "algo", "experiment")


class UsageError(ValueError):
  """Bad input found before any compilation; the entry points print it as one line and exit with code 2."""


# Where a resumed run lives: the resumed folder, else run_dir (used by hydra.run.dir).
OmegaConf.register_new_resolver("hrl_run_dir", lambda resume, run_dir: resume or run_dir, replace=True)


def _required(key: str, what: str):
  """${hrl_required:KEY,WHAT} in a preset: a value the command line must give (yaml's ??? would not
  override the default of the schema)."""
  raise UsageError(f"{key} is required: pass {key}=<{what}>")


OmegaConf.register_new_resolver("hrl_required", _required, replace=True)


@dataclasses.dataclass
class DistributedKeys:
  """Several hosts: one process per host, all started with the same command (README: several GPUs)."""

  coordinator_address: Optional[str] = "${oc.env:JAX_COORDINATOR_ADDRESS,null}"  # host:port of process 0; or env JAX_COORDINATOR_ADDRESS
  num_processes: int = "${oc.decode:${oc.env:JAX_NUM_PROCESSES,1}}"  # processes in the run (1: one host); or env JAX_NUM_PROCESSES
  process_id: int = "${oc.decode:${oc.env:JAX_PROCESS_ID,0}}"  # this process, 0 .. num_processes - 1 (0 writes the run folder); or env JAX_PROCESS_ID


@dataclasses.dataclass
class RunKeys:
  """What a run is of and where it goes: not part of what the trainer computes."""

  task: str = DEFAULT_TASK  # a registered task (hrl_mjx.tasks.names()) or pkg.module:Attr of your own
  run_dir: str = "runs/${now:%Y-%m-%d_%H-%M-%S}"  # where config, metrics, TensorBoard events and checkpoints go
  resume: Optional[str] = None  # a run folder to continue from its latest checkpoint (its config is reused)
  overwrite: bool = False  # replace the run that run_dir holds (it goes once the new run has its first checkpoint)
  # tensorboard: metrics.csv and TensorBoard events | wandb: Weights & Biases too (pip install "hrl_mjx[wandb]";
  # WANDB_MODE=offline keeps it in RUN_DIR/wandb/, `wandb sync` uploads it later)
  logger: str = "tensorboard"
  wandb_project: str = "hrl_mjx"  # the W&B project of logger=wandb
  devices: Optional[int] = None  # data parallelism: null all local devices, N the first N; envs and minibatches must split evenly
  distributed: DistributedKeys = dataclasses.field(default_factory=DistributedKeys)


def _schema(name: str, keys: tuple[str, ...], base: tuple = ()) -> type:
  """A (mutable) dataclass of TrainConfig's `keys`, with their types and defaults: Hydra's schema of them."""
  hints = typing.get_type_hints(TrainConfig)
  fields = {f.name: f for f in dataclasses.fields(TrainConfig)}
  return dataclasses.make_dataclass(name, [(k, hints[k], dataclasses.field(default=fields[k].default)) for k in keys],
                                    bases=base)


AlgoKeys = _schema("AlgoKeys", ALGO_KEYS)
TopKeys = _schema("TopKeys", TRAIN_KEYS, (RunKeys,))


@dataclasses.dataclass
class Schema(TopKeys):
  env: Any = None  # the task's config (the env group)
  algo: Any = None  # AlgoKeys (the algo group)


def env_option(task: str) -> str:
  """The env group's option of a task: its name, with what Hydra's override syntax would misread replaced."""
  return re.sub(r"[^A-Za-z0-9_]", "_", task)


def _editable(node: DictConfig) -> DictConfig:
  OmegaConf.set_readonly(node, False)  # a frozen dataclass gives a read-only node; Hydra merges overrides into it
  return node


_registered: list = []  # the (task, config) pairs register_configs last stored; held, so that `is` compares them


def register_configs() -> None:
  """Register the schema and every registered task's config with Hydra (again after tasks.register). Storing takes
  a third of a compose: it is skipped while the tasks and their configs are those stored last."""
  cs = ConfigStore.instance()
  now = [(name, tasks.get(name).default_config) for name in tasks.names()]
  if len(now) == len(_registered) and all(n == m and c is d for (n, c), (m, d) in zip(now, _registered)) \
      and "hrl_mjx_schema.yaml" in cs.repo:
    return
  cs.store(name="hrl_mjx_schema", node=Schema)
  cs.store(group="algo", name="ppo", node=AlgoKeys)
  for name in tasks.names():
    default = tasks.get(name).default_config
    node = _editable(OmegaConf.structured(default)) if default is not None else OmegaConf.create({})
    cs.store(group="env", name=env_option(name), node=node)
  _registered[:] = now


def with_task_option(overrides: list[str]) -> list[str]:
  """The overrides with env=<the task's option> added where task=NAME is given and env= is not: the task's
  config becomes the env group's default. Imports and registers a pkg.module:Attr task (UsageError if it
  cannot); register_configs() then hands its config to Hydra."""
  task = next((o.split("=", 1)[1] for o in overrides if o.startswith("task=")), None)
  if task is None:
    return list(overrides)
  try:
    tasks.get(task)
  except tasks.TaskError as e:
    raise UsageError(str(e)) from None
  if any(o.split("=", 1)[0] == "env" for o in overrides):
    return list(overrides)
  return list(overrides) + [f"env={env_option(task)}"]


def compose(overrides: list[str] | None = None, config_name: str = "config") -> DictConfig:
  """The composed config for command-line style overrides (for notebooks and tests); UsageError naming the key
  of a value its type refuses, an unknown group option or bad syntax."""
  from hydra import compose as hydra_compose
  from hydra import initialize_config_dir

  overrides = with_task_option(list(overrides or [])) if config_name == "config" else list(overrides or [])
  register_configs()
  with initialize_config_dir(config_dir=CONFIG_DIR, version_base=None):
    try:
      return hydra_compose(config_name, overrides=overrides, return_hydra_config=False)
    except UsageError:
      raise
    except Exception as e:  # Hydra's and OmegaConf's own errors (the parser's name no key: syntax_error does)
      raise UsageError(syntax_error(overrides) or one_line(e)) from None


def syntax_error(overrides: list[str]) -> str | None:
  """The one-line error, naming the key, for the first override that Hydra's parser refuses (`tau=[1`), else None."""
  from hydra.core.override_parser.overrides_parser import OverridesParser

  parser = OverridesParser.create()
  for override in overrides:
    try:
      parser.parse_override(override)
    except Exception as e:  # Hydra's OverrideParseException
      return f"{override.split('=', 1)[0]}: {override!r} is no valid override ({one_line(e)})"
  return None


def enable_compilation_cache() -> None:
  """JAX's persistent compilation cache: a second run of the same shapes skips most compiling."""
  import jax

  path = os.environ.get("HRL_MJX_JAX_CACHE", os.path.expanduser("~/.cache/hrl_mjx/jax"))
  jax.config.update("jax_compilation_cache_dir", path)
  jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
  jax.config.update("jax_persistent_cache_min_entry_size_bytes", -1)


def one_line(error: Exception) -> str:
  """An OmegaConf or Hydra error as one line that names the key: 'env.c1: Value ... could not be converted'."""
  inner = error
  while inner is not None and not isinstance(inner, OmegaConfBaseException):
    inner = inner.__cause__ or inner.__context__  # Hydra wraps OmegaConf's error: "Error merging override ..."
  if inner is not None and getattr(inner, "full_key", None):
    error = inner
  if isinstance(error, OmegaConfBaseException):
    message = (str(getattr(error, "msg", "") or error).strip().splitlines() or [type(error).__name__])[0]
    key = getattr(error, "full_key", None)
    return f"{key}: {message}" if key else message
  text = str(error).strip() or str(error.__cause__ or "").strip() or type(error).__name__  # Hydra may wrap an empty one
  return text.splitlines()[0]


def task_config(task_name: str, values: dict) -> Any:
  """The task's config with `values` (a composed or saved env node) in place of its defaults; UsageError naming
  a key or value its config refuses."""
  try:
    task = tasks.get(task_name)
  except tasks.TaskError as e:
    raise UsageError(str(e)) from None
  default = task.default_config
  if default is not None:  # YAML gives lists where the dataclass holds tuples
    kinds = {f.name: f.default for f in dataclasses.fields(default)}
    values = {k: tuple(v) if isinstance(kinds.get(k), tuple) and isinstance(v, list) else v for k, v in values.items()}
    for k, v in values.items():  # the schema checks a tuple's items, not their number, nor what an interpolation gave
      if isinstance(kinds.get(k), tuple) and (not isinstance(v, tuple) or len(v) != len(kinds[k])):
        raise UsageError(f"env.{k}={list(v) if isinstance(v, tuple) else v!r} is invalid: must be a list of "
                         f"{len(kinds[k])} values, as {list(kinds[k])!r}")
  try:
    return tasks.config_with(task, None, **values)
  except tasks.TaskError as e:
    raise UsageError(str(e)) from None
  except (TypeError, ArithmeticError) as e:  # the task's own checks, broken by a value: name those that differ
    changed = [f"env.{k}={v!r}" for k, v in values.items() if repr(getattr(default, k, None)) != repr(v)]
    raise UsageError(f"env: {e}" + (f" (given {', '.join(changed)})" if changed else "")) from None
  except ValueError as e:
    raise UsageError(str(e)) from None


def build_configs(cfg: DictConfig):
  """(TrainConfig, the task's config) from a composed or saved config; UsageError naming the offending key.
  A run folder of an older version has no task key: it is of the grasp task."""
  try:
    raw = OmegaConf.to_container(cfg, resolve=True, throw_on_missing=True)  # ??? would reach the task's checks
  except InterpolationResolutionError as e:  # ${hrl_required:...} names a value the command line must give
    inner = e
    while inner is not None and not isinstance(inner, UsageError):
      inner = inner.__cause__ or inner.__context__
    if inner is None:
      raise UsageError(one_line(e)) from None
    raise inner from None
  except OmegaConfBaseException as e:  # a value the schema's type refuses
    raise UsageError(one_line(e)) from None
  known = set(TRAIN_KEYS) | set(RUN_KEYS) | set(LAUNCH_KEYS) | set(GROUPS)
  unknown = sorted(set(raw) - known)
  if unknown:
    raise UsageError(f"unknown key {unknown[0]!r}: allowed top-level keys are {', '.join(sorted(known - {'experiment'}))}")
  env_cfg = task_config(raw.get("task") or DEFAULT_TASK, dict(raw.get("env") or {}))
  values = {k: raw[k] for k in TRAIN_KEYS if k in raw} | dict(raw.get("algo") or {})
  if isinstance(getattr(env_cfg, "episode_length", None), int):
    values["episode_length"] = env_cfg.episode_length
  try:
    train_cfg = TrainConfig.from_dict(values)
  except ConfigError as e:
    raise UsageError(str(e)) from None
  build_launch(cfg)
  return train_cfg, env_cfg


def check_logger(cfg: DictConfig) -> str:
  """The run's logger (older run folders have none: tensorboard); UsageError for another value, or for
  logger=wandb where the wandb package is missing."""
  import importlib.util

  logger = cfg.get("logger") or "tensorboard"
  if logger not in LOGGERS:
    raise UsageError(f"logger={logger!r} is invalid: must be one of {', '.join(LOGGERS)}")
  if logger == "wandb" and importlib.util.find_spec("wandb") is None:
    raise UsageError("logger=wandb needs the wandb package: pip install \"hrl_mjx[wandb]\"")
  return logger


def build_launch(cfg: DictConfig) -> LaunchConfig:
  """LaunchConfig (devices, multi-host settings) of a composed config; UsageError naming the key.
  Run folders of older versions lack the keys: one process, all its devices."""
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


def multirun_jobs(overrides: list[str]) -> list[list[str]]:
  """The overrides of each job of a multirun (`-m tau=5,10 seed=range(3)`: the product of the sweeps, in the
  order Hydra's basic sweeper runs them), so that every job is checked before the first starts."""
  import itertools

  from hydra.core.override_parser.overrides_parser import OverridesParser

  parsed = OverridesParser.create().parse_overrides(overrides)
  choices = [[f"{o.get_key_element()}={v}" for v in o.sweep_string_iterator()] if o.is_sweep_override() else [line]
             for o, line in zip(parsed, overrides)]
  return [list(job) for job in itertools.product(*choices)]


_MISSING = object()


def unknown_override(base: DictConfig, argv: list[str]) -> str | None:
  """The one-line error for the first `key=value` of argv whose key `base` lacks, else None."""
  for arg in argv:
    if arg.startswith("-") or "=" not in arg:
      continue
    key = arg.split("=", 1)[0]
    if key.startswith(("+", "~", "hydra")) or key in GROUPS:
      continue
    try:
      absent = OmegaConf.select(base, key, default=_MISSING, throw_on_missing=True) is _MISSING
    except MissingMandatoryValue:  # a key whose value the command line must give (???)
      absent = False
    if absent:
      parent = key.rsplit(".", 1)[0] if "." in key else None
      node = OmegaConf.select(base, parent) if parent else base
      allowed = ", ".join(sorted(str(k) for k in node)) if isinstance(node, DictConfig) else "none"
      return f"unknown key {key!r}: allowed keys{' of ' + parent if parent else ''} are {allowed}"
  return None


def fail(error: Exception | str, code: int) -> None:
  """One line on stderr, then exit at once: orbax's and tensorstore's background threads can print
  tracebacks while the interpreter tears down after a failed restore."""
  print(f"error: {error}", file=sys.stderr, flush=True)
  sys.stdout.flush()
  os._exit(code)


# --- the other entry points' keys (evaluate, render) --------------------------------------------------

GL_BACKENDS = ("egl", "osmesa", "glfw")  # the OpenGL backends MUJOCO_GL names (MuJoCo reads it once, when imported)


def register_keys(name: str, keys: type) -> None:
  """Hydra's config `name`: the defaults of `keys`, the dataclass of an entry point's keys, stored untyped, so
  that the entry point's checker judges each value the command line gives as it judges the Python API's."""
  ConfigStore.instance().store(name=name, node=OmegaConf.create({f.name: f.default for f in dataclasses.fields(keys)}))


def check_command(argv: list[str], config_name: str, check) -> None:
  """Check an entry point's command line before Hydra starts: UsageError for a key that config `config_name` lacks,
  bad override syntax, an interpolation that does not resolve, or a value that `check` (the entry point's checker,
  given the composed values, a required key left out as "???") refuses; each job of a multirun is checked."""
  overrides = [a for a in argv if "=" in a and not a.startswith(("-", "hydra"))]
  error = syntax_error(overrides)
  if error:
    raise UsageError(error)
  jobs = multirun_jobs(overrides) if any(a in ("-m", "--multirun") for a in argv) else [overrides]
  for i, job in enumerate(jobs):
    try:
      cfg = compose(job, config_name)
    except UsageError as e:  # an unknown key: Hydra's message is six lines, unknown_override's one
      raise UsageError(unknown_override(compose([], config_name), job) or str(e)) from None
    try:
      check(OmegaConf.to_container(cfg, resolve=True, throw_on_missing=False))
    except OmegaConfBaseException as e:
      raise UsageError(one_line(e)) from None
    except UsageError as e:
      raise UsageError(f"{e} (multirun job {i}: {' '.join(job)})" if len(jobs) > 1 else str(e)) from None


def prevalidate(argv: list[str], config_name: str, check) -> None:
  """check_command for an entry point's `main`: a bad command line is one line on stderr and exit code 2, before
  Hydra starts, and nothing is written."""
  try:
    check_command(argv, config_name, check)
  except UsageError as e:
    fail(e, 2)


def _allowed(kind) -> tuple[str, Any]:
  """(what the annotation `kind` allows, in words; the test of a value)."""
  args = typing.get_args(kind)
  if typing.get_origin(kind) is typing.Literal:
    return "one of " + ", ".join(map(str, args)), lambda v: any(type(v) is type(a) and v == a for a in args)
  if type(None) in args:  # Optional[X]
    words, ok = _allowed(next(a for a in args if a is not type(None)))
    return f"{words} or null", lambda v: v is None or ok(v)
  return {int: ("an integer", is_int), float: ("a finite number", lambda v: is_number(v) and math.isfinite(v)),
          bool: ("true or false", lambda v: isinstance(v, bool)),
          str: ("a non-empty string", lambda v: isinstance(v, str) and v != "")}[kind]


def check_types(keys) -> None:
  """UsageError naming the first field of the dataclass instance `keys` whose value its annotation refuses, read
  strictly (a bool is no integer, "3" no number): int, float (finite; an int too), bool, str (not empty), a
  Literal's values, and Optional of those."""
  hints = typing.get_type_hints(type(keys))
  for f in dataclasses.fields(keys):
    words, ok = _allowed(hints[f.name])
    if not ok(getattr(keys, f.name)):
      raise UsageError(f"{f.name}={getattr(keys, f.name)!r} is invalid: must be {words}")


def check_mujoco_gl() -> None:
  """Import MuJoCo, which reads MUJOCO_GL then: UsageError naming the variable where MuJoCo refuses its value."""
  try:
    import mujoco  # noqa: F401
  except RuntimeError as e:
    if "MUJOCO_GL" not in str(e):
      raise
    raise UsageError(f"MUJOCO_GL={os.environ.get('MUJOCO_GL')!r} is invalid: must be one of {', '.join(GL_BACKENDS)}, "
                     "or unset (import hrl_mjx then picks one)") from None


class _MainThreadStderr:
  """A stderr that drops what threads other than the main one write."""

  def __init__(self, stream):
    self._stream = stream

  def write(self, text):
    return self._stream.write(text) if threading.current_thread() is threading.main_thread() else len(text)

  def __getattr__(self, name):
    return getattr(self._stream, name)


def mute_other_threads() -> None:
  """Keep stderr for the main thread (a command's one-line errors): after a failed orbax read, tensorstore's
  callbacks on other threads can print tracebacks of their own ('Event loop is closed')."""
  if not isinstance(sys.stderr, _MainThreadStderr):
    sys.stderr = _MainThreadStderr(sys.stderr)
