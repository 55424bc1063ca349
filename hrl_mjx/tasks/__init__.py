"""The task registry, as MuJoCo Playground's: a task is a brax `Env` and its default config.

    env = hrl_mjx.tasks.load("grasp", action_mode="cartesian")
    hrl_mjx.tasks.names()                      # ('grasp', ...)
    hrl_mjx.tasks.register("my_task", make_env, MyConfig())

A task's env puts its sub-task rewards by name in `state.info["subtask_rewards"]` (a dict; the order of
`env.subtask_names` says which one the manager's alpha weighs, the first) and its task reward in
`state.reward`, which flat PPO and the manager optimise. A task named "pkg.module:Attr" is imported on
first use: the module may register tasks itself, or Attr is an Env class (its `default_config()`, if it
has one, gives the config) or a factory `make_env(config)`.
"""

from __future__ import annotations

import dataclasses
import importlib
from typing import Any, Callable


class TaskError(ValueError):
  """An unknown task, or overrides its config does not have; the message names the allowed values."""


@dataclasses.dataclass(frozen=True)
class Task:
  name: str
  make_env: Callable[[Any], Any]  # config -> brax Env
  default_config: Any  # a dataclass instance (its fields are the CLI's env.* keys), or None
  scene: str | None = None  # the MJCF file the env steps, where it has one (render draws it)


_REGISTRY: dict[str, Task] = {}


def register(name: str, make_env: Callable[[Any], Any], default_config: Any = None, scene: str | None = None) -> Task:
  """Add (or replace) a task. `default_config`: a dataclass instance, or None for an env without settings."""
  if default_config is not None and not (dataclasses.is_dataclass(default_config) and not isinstance(default_config, type)):
    raise TaskError(f"task {name!r}: default_config must be a dataclass instance or None, not {type(default_config).__name__}")
  task = Task(name, make_env, default_config, scene)
  _REGISTRY[name] = task
  return task


def names() -> tuple[str, ...]:
  """The registered tasks' names, in the order they were registered."""
  return tuple(_REGISTRY)


def get(name: str) -> Task:
  """The task of a registered name, or of "pkg.module:Attr" (imported and registered under that name)."""
  if name in _REGISTRY:
    return _REGISTRY[name]
  if not isinstance(name, str) or ":" not in name:
    raise TaskError(f"task={name!r} is invalid: must be one of {', '.join(names())} or a module:attribute "
                    "(an Env class or a factory) of your own")
  module_name, _, attr = name.partition(":")
  try:
    module = importlib.import_module(module_name)
  except ImportError as e:
    raise TaskError(f"task={name!r} is invalid: cannot import {module_name!r} ({e})") from None
  if name in _REGISTRY:  # the module registered it itself
    return _REGISTRY[name]
  if attr in _REGISTRY and attr not in _BUILTIN:
    return _REGISTRY[attr]
  target = getattr(module, attr, None)
  if target is None:
    raise TaskError(f"task={name!r} is invalid: {module_name} has no attribute {attr!r}")
  if isinstance(target, type):  # an Env class: its default_config(), if any; built as cls(config)
    default = target.default_config() if hasattr(target, "default_config") else None
    make = (lambda config: target(config)) if default is not None else (lambda config: target())
    return register(name, make, default)
  if callable(target):
    return register(name, target, None)
  raise TaskError(f"task={name!r} is invalid: {module_name}.{attr} is neither an Env class nor a factory")


def config_with(task: Task, config: Any = None, **overrides) -> Any:
  """The task's config: `config` (default: the task's default) with `overrides` replaced; TaskError naming a
  key the config does not have. The config's own checks (its __post_init__) run here too."""
  config = task.default_config if config is None else config
  if not overrides:
    return config
  if config is None:
    raise TaskError(f"task {task.name!r} has no config: {', '.join(sorted(overrides))} cannot be set")
  fields = {f.name for f in dataclasses.fields(config)}
  unknown = sorted(set(overrides) - fields)
  if unknown:
    raise TaskError(f"unknown key 'env.{unknown[0]}' of task {task.name!r}: allowed are {', '.join(sorted(fields))}")
  return dataclasses.replace(config, **overrides)


def load(name: str, config: Any = None, **overrides) -> Any:
  """The env of task `name`, with its default config (or `config`) and any field overrides."""
  task = get(name)
  return task.make_env(config_with(task, config, **overrides))


def _register_builtin() -> None:
  from hrl_mjx.tasks import grasp, pick_place

  register("grasp", grasp.make_env, grasp.default_config(), scene=grasp.SCENE)
  register("pick_place", pick_place.make_env, pick_place.default_config(), scene=pick_place.SCENE)


_register_builtin()
_BUILTIN = frozenset(_REGISTRY)
