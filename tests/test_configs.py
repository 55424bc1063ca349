"""Every shipped config composes, its defaults are the dataclasses' own, and values are type-checked."""

import dataclasses
import glob
import os

import pytest
from omegaconf import OmegaConf

from cli_utils import ROOT
from hrl_mjx import tasks
from hrl_mjx.cli import ALGO_KEYS, CONFIG_DIR, TRAIN_KEYS, UsageError, build_configs, compose, one_line
from hrl_mjx.config import TrainConfig
from hrl_mjx.tasks.grasp import GraspConfig


def experiments():
  return sorted(os.path.splitext(os.path.basename(p))[0] for p in glob.glob(os.path.join(CONFIG_DIR, "experiment", "*.yaml")))


def test_configs_ship_inside_the_package():
  import hrl_mjx

  assert os.path.dirname(CONFIG_DIR) == os.path.dirname(os.path.abspath(hrl_mjx.__file__))
  assert os.path.isfile(os.path.join(CONFIG_DIR, "config.yaml")) and experiments()


def test_the_defaults_are_the_dataclasses_defaults():
  """One source of every default: the composed config, with nothing set, is TrainConfig() and GraspConfig()."""
  train_cfg, env_cfg = build_configs(compose())
  assert train_cfg == TrainConfig(episode_length=GraspConfig().episode_length)
  assert env_cfg == GraspConfig()
  cfg = compose()
  assert set(cfg.algo) == set(ALGO_KEYS) and set(TRAIN_KEYS) <= set(cfg)
  assert set(cfg.env) == {f.name for f in dataclasses.fields(GraspConfig)}
  assert set(ALGO_KEYS) | set(TRAIN_KEYS) | {"episode_length"} == {f.name for f in dataclasses.fields(TrainConfig)}


def test_no_yaml_restates_a_default():
  """config.yaml holds the defaults list and Hydra's settings only: a key written there would be a second default."""
  main = OmegaConf.load(os.path.join(CONFIG_DIR, "config.yaml"))
  assert set(main) == {"defaults", "hydra"}


@pytest.mark.parametrize("option", experiments())
def test_every_experiment_composes(option):
  if option == "klimek":  # needs the two skill runs (tests/test_skills.py)
    with pytest.raises(UsageError, match="reacher_run is required"):
      build_configs(compose([f"experiment={option}"]))
    return
  train_cfg, env_cfg = build_configs(compose([f"experiment={option}"]))
  assert train_cfg.episode_length == env_cfg.episode_length


@pytest.mark.parametrize("option", experiments())
def test_experiment_presets_override_the_defaults(option):
  """Every key an experiment file sets reaches the composed config (the schema's defaults must not
  win over the preset), and a command-line key still wins over the preset."""
  preset = OmegaConf.load(os.path.join(CONFIG_DIR, "experiment", f"{option}.yaml"))
  cfg = OmegaConf.to_container(compose([f"experiment={option}"]))  # unresolved: ${hrl_required:...} stays
  for key, value in OmegaConf.to_container(preset).items():
    if key == "defaults":  # the preset's own defaults list (a task's env group): not a key of the config
      continue
    if isinstance(value, dict):
      for sub, v in value.items():
        assert cfg[key][sub] == v, f"{option}: {key}.{sub}"
    else:
      assert cfg[key] == value, f"{option}: {key}"
  assert compose([f"experiment={option}", "tau=25"]).tau == 25


def test_every_registered_task_is_an_env_option():
  for name in tasks.names():  # tau=1 divides any task's episode length (other tests may register tasks)
    assert build_configs(compose([f"task={name}", "tau=1"]))[1] == tasks.get(name).default_config


@pytest.mark.parametrize("word,value", [("yes", True), ("on", True), ("true", True), ("no", False), ("off", False)])
def test_booleans_take_yaml_words(word, value):
  assert build_configs(compose([f"env.obs_contact={word}"]))[1].obs_contact is value


@pytest.mark.parametrize("override,key", [("env.obs_contact=maybe", "env.obs_contact"), ("tau=ten", "tau"),
                                          ("algo.worker_hidden=5", "algo.worker_hidden"), ("overwrite=nope", "overwrite")])
def test_a_value_of_the_wrong_type_names_its_key(override, key):
  with pytest.raises(Exception) as info:
    compose([override])
  line = one_line(info.value)
  assert line.startswith(f"{key}: ") and "\n" not in line, line


@pytest.mark.parametrize("task", ["grasp", "pick_place"])
def test_docs_cli_names_every_key(task):
  """docs/cli.md, the page of every command and key, names each key the CLI takes for each shipped task."""
  text = open(os.path.join(ROOT, "docs", "cli.md")).read()

  def keys(node, prefix=""):
    for k, v in node.items():
      if isinstance(v, dict) and k in ("env", "algo", "distributed"):
        yield from keys(v, f"{prefix}{k}.")
      else:
        yield prefix + k

  missing = [k for k in keys(OmegaConf.to_container(compose([f"task={task}"]))) if f"`{k}`" not in text]
  assert not missing, f"docs/cli.md names no {', '.join(missing)}"
