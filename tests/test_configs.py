"""Every shipped config composes and turns into valid TrainConfig and GraspConfig objects."""

import glob
import os

import pytest

from hrl_mjx.train import CONFIG_DIR, UsageError, build_configs, compose


def group_options(group):
  return sorted(os.path.splitext(os.path.basename(p))[0] for p in glob.glob(os.path.join(CONFIG_DIR, group, "*.yaml")))


def test_default_config_is_the_documented_one():
  train_cfg, env_cfg = build_configs(compose())
  assert train_cfg.tau == 20 and train_cfg.envs == 512 and train_cfg.mode == "hierarchical"
  assert env_cfg.episode_length == 500 and train_cfg.episode_length == 500


@pytest.mark.parametrize("group", ["env", "algo", "experiment"])
def test_every_group_option_composes(group):
  for option in group_options(group):
    if (group, option) == ("experiment", "klimek"):  # needs the two skill runs (tests/test_skills.py)
      with pytest.raises(UsageError, match="reacher_run is required"):
        build_configs(compose([f"{group}={option}"]))
      continue
    train_cfg, env_cfg = build_configs(compose([f"{group}={option}"]))
    assert train_cfg.episode_length == env_cfg.episode_length


def test_yaml_keys_match_the_dataclasses():
  """A key added to a dataclass but not to the yaml (or the other way round) is caught here."""
  import dataclasses

  from hrl_mjx.config import TrainConfig
  from hrl_mjx.envs.grasp import GraspConfig
  from hrl_mjx.train import TRAIN_KEYS

  cfg = compose()
  assert set(cfg.env) == {f.name for f in dataclasses.fields(GraspConfig)}
  assert set(cfg.algo) | set(TRAIN_KEYS) | {"episode_length"} == {f.name for f in dataclasses.fields(TrainConfig)}


@pytest.mark.parametrize("option", group_options("experiment"))
def test_experiment_presets_override_the_defaults(option):
  """Every key an experiment file sets reaches the composed config (config.yaml's own keys must not
  win over the preset), and a command-line key still wins over the preset."""
  from omegaconf import OmegaConf

  preset = OmegaConf.load(os.path.join(CONFIG_DIR, "experiment", f"{option}.yaml"))
  cfg = OmegaConf.to_container(compose([f"experiment={option}"]))  # unresolved: ${hrl_required:...} stays
  for key, value in OmegaConf.to_container(preset).items():
    if isinstance(value, dict):
      for sub, v in value.items():
        assert cfg[key][sub] == v, f"{option}: {key}.{sub}"
    else:
      assert cfg[key] == value, f"{option}: {key}"
  assert compose([f"experiment={option}", "tau=25"]).tau == 25
