"""Klimek et al.'s baseline: a hard-choice (Bernoulli) manager over two frozen flat skills."""

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from omegaconf import OmegaConf

from hrl_mjx.agents import networks
from hrl_mjx.checkpoint import Checkpointer
from hrl_mjx.config import ConfigError, TrainConfig
from hrl_mjx.tasks.grasp import GraspEnv
from hrl_mjx.rollout import normalize, worker_input
from hrl_mjx.cli import UsageError, build_configs, compose
from hrl_mjx.runs import check_skills, frozen_worker, load_skill
from hrl_mjx.trainer import make_trainer

from cli_utils import TINY, cli


def test_choice_manager_is_a_bernoulli_over_0_and_1():
  logit = jnp.array([-2.0, 0.0, 1.5])
  p = jax.nn.sigmoid(logit)
  draws = jax.vmap(lambda k: networks.bernoulli_sample(k, logit))(jax.random.split(jax.random.PRNGKey(0), 20000))
  assert set(np.unique(draws).tolist()) == {0.0, 1.0}
  np.testing.assert_allclose(draws.mean(0), p, atol=0.015)
  manager = networks.make_manager(3, [8], action="choice")
  np.testing.assert_allclose(manager.log_prob(jnp.ones(3), logit), jnp.log(p), rtol=1e-5)
  np.testing.assert_allclose(manager.log_prob(jnp.zeros(3), logit), jnp.log1p(-p), rtol=1e-5)
  np.testing.assert_allclose(manager.entropy(logit), -(p * jnp.log(p) + (1 - p) * jnp.log1p(-p)), rtol=1e-5)
  np.testing.assert_array_equal(manager.mode(logit), [0.0, 0.0, 1.0])


def test_frozen_skills_need_both_runs_and_a_choice_manager():
  with pytest.raises(ConfigError, match="reacher_run"):
    TrainConfig(reacher_run="a", manager_action="choice").validate()
  with pytest.raises(ConfigError, match="manager_action"):
    TrainConfig(reacher_run="a", gripper_run="b").validate()
  with pytest.raises(ConfigError, match="mode=flat"):
    TrainConfig(mode="flat", reacher_run="a", gripper_run="b", manager_action="choice").validate()
  with pytest.raises(ConfigError, match="manager_action"):
    TrainConfig(manager_action="hard").validate()
  with pytest.raises(ConfigError, match="alpha_bias=0"):
    TrainConfig(reacher_run="a", gripper_run="b", manager_action="choice", alpha_bias=0.5).validate()


def _skill_run(folder, alpha, seed):
  """A flat run folder (config + checkpoint) acting as a skill: fresh worker params, and zeros for the
  env state that a skill never uses (so nothing is compiled)."""
  cfg = compose([*TINY, "mode=flat", "flat_reward=blended", f"flat_alpha={alpha}", f"seed={seed}", f"run_dir={folder}"])
  train_cfg, env_cfg = build_configs(cfg)
  trainer = make_trainer(GraspEnv(env_cfg), train_cfg)
  key = jax.random.PRNGKey(seed)
  state = jax.tree.map(lambda x: np.zeros(x.shape, x.dtype), jax.eval_shape(trainer.init, key))
  state = state.replace(worker_params=trainer.worker.init(key))
  # Distinct observation statistics, so that each skill's own normaliser matters.
  state = state.replace(normalizer=state.normalizer.replace(mean=state.normalizer.mean + seed,
                                                            std=state.normalizer.std + 1.0))
  os.makedirs(folder)
  OmegaConf.save(cfg, os.path.join(folder, "config.yaml"), resolve=True)
  ckpt = Checkpointer(folder)
  ckpt.save(1, state)
  ckpt.close()
  return folder


@pytest.fixture(scope="module")
def klimek(tmp_path_factory):
  root = tmp_path_factory.mktemp("skills")
  reacher, gripper = _skill_run(str(root / "reacher"), 1.0, 1), _skill_run(str(root / "gripper"), 0.0, 2)
  cfg = compose(["experiment=klimek", *TINY, f"reacher_run={reacher}", f"gripper_run={gripper}"])
  train_cfg, env_cfg = build_configs(cfg)
  trainer = make_trainer(GraspEnv(env_cfg), train_cfg, worker=frozen_worker(train_cfg))
  return trainer, load_skill(reacher), load_skill(gripper), root


def test_switch_worker_acts_as_the_chosen_skill(klimek):
  trainer, reacher, gripper, _ = klimek
  obs = jax.random.normal(jax.random.PRNGKey(0), (6, trainer.env.observation_size))
  alpha = jnp.array([1.0, 0.0, 1.0, 0.0, 0.0, 1.0])
  params = trainer.worker.init(jax.random.PRNGKey(0))  # the frozen pair
  action = trainer.worker.mode(trainer.worker.dist(params, worker_input(trainer.cfg, obs, alpha)))

  def mean(skill, a):
    x = worker_input(skill.cfg, normalize(skill.cfg, skill.params["normalizer"], obs), jnp.full(6, a))
    return skill.level.mode(skill.level.dist(skill.params["params"], x))

  expected = np.where(alpha[:, None] > 0.5, mean(reacher, 1.0), mean(gripper, 0.0))
  np.testing.assert_allclose(action, expected, rtol=1e-6)
  assert not np.allclose(mean(reacher, 1.0), mean(gripper, 0.0))
  assert trainer.cfg.tau == 10 and trainer.cfg.manager_action == "choice"


def test_klimek_iteration_trains_the_manager_only():
  """An iteration of the hard-choice manager over two frozen skills (on the toy env: the trainer's logic, not the
  scene's, is under test) moves the manager and no skill, and logs no worker losses."""
  from hrl_mjx.skills import Skill, switch_worker
  from toy_env import CountingEnv

  env = CountingEnv([7.0, 0.0, 5.0, 0.0, 9.0, 0.0, 3.0, 0.0])
  small = dict(tau=5, envs=8, episode_length=20, windows_per_iter=4, num_minibatches=1, worker_hidden=(8,),
               manager_hidden=(8,))
  skills = []
  for seed, alpha in ((1, 1.0), (2, 0.0)):  # the reacher (alpha = 1) and the gripper (alpha = 0)
    flat = make_trainer(env, TrainConfig(mode="flat", flat_reward="blended", flat_alpha=alpha, seed=seed, **small))
    ts = flat.init(jax.random.PRNGKey(seed))
    skills.append(Skill(flat.worker, flat.cfg, {"params": ts.worker_params, "normalizer": ts.normalizer}))
  cfg = TrainConfig(manager_action="choice", reacher_run="r", gripper_run="g", **small)
  trainer = make_trainer(env, cfg, worker=switch_worker(*skills))
  state = trainer.init(jax.random.PRNGKey(0))
  new, metrics = jax.jit(trainer.iteration)(state)
  same = jax.tree.map(lambda a, b: bool(jnp.array_equal(a, b)), state.worker_params, new.worker_params)
  assert all(jax.tree.leaves(same)), "the frozen skills must not change"
  moved = jax.tree.map(lambda a, b: bool(jnp.any(a != b)), state.manager_params, new.manager_params)
  assert any(jax.tree.leaves(moved)), "the manager must learn"
  assert not any(k.startswith("worker_") for k in metrics)
  assert 0.1 < float(metrics["alpha_mean"]) < 0.9  # a fresh manager picks either skill
  assert float(metrics["alpha_std"]) > 0.3  # hard choices: alpha is 0 or 1, never in between


def checked(overrides):
  check_skills(*build_configs(compose(overrides)))


def test_a_frozen_worker_goes_with_skill_runs_only(klimek):
  trainer = klimek[0]
  with pytest.raises(ValueError, match="frozen worker"):
    make_trainer(trainer.env, trainer.cfg)  # skills named, none handed over
  with pytest.raises(ValueError, match="frozen worker"):
    make_trainer(trainer.env, TrainConfig(), worker=trainer.worker)


def test_skill_runs_are_checked_before_compiling(klimek, trained):
  root = klimek[3]
  with pytest.raises(UsageError, match="reacher_run=.*must be a flat run"):
    checked(["experiment=klimek", *TINY, f"reacher_run={trained}", f"gripper_run={root / 'gripper'}"])
  with pytest.raises(UsageError, match="reacher_run=.*flat_alpha=1.0"):  # the two swapped
    checked(["experiment=klimek", *TINY, f"reacher_run={root / 'gripper'}", f"gripper_run={root / 'reacher'}"])
  with pytest.raises(UsageError, match="reacher_run=.*env.episode_length is 50"):
    checked(["experiment=klimek", *TINY, "env.episode_length=40", f"reacher_run={root / 'reacher'}",
            f"gripper_run={root / 'gripper'}"])
  with pytest.raises(UsageError, match="gripper_run=.*must be a run folder"):
    checked(["experiment=klimek", *TINY, f"reacher_run={root / 'reacher'}", f"gripper_run={root / 'nope'}"])
  proc = cli("hrl_mjx.train", "experiment=klimek", f"run_dir={root / 'k'}", check=False)
  lines = [line for line in proc.stderr.splitlines() if line.strip()]
  assert proc.returncode == 2 and lines == ["error: reacher_run is required: pass reacher_run=<the run folder of "
                                            "experiment=klimek_reacher>"], proc.stderr[-2000:]
  assert not os.path.exists(root / "k")
