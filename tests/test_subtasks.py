"""A manager over K > 2 sub-tasks: weights on the simplex, constant within a window, eq. 17 as a dot
product, the generalised bias, and K = 2 left exactly as the paper's alpha."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats

from hrl_mjx import rewards
from hrl_mjx.agents import networks
from hrl_mjx.config import TrainConfig
from hrl_mjx.rollout import init_runner
from hrl_mjx.trainer import make_trainer, policy_factory, policy_params

from toy_env import CountingEnv

TAU = 5
SUB = np.array([1.0, 2.0, 4.0])  # each sub-task's reward: a blend's value tells the weights apart


class ThreeEnv(CountingEnv):
  subtask_names = ("a", "b", "c")

  def _sub(self, state):
    return state.replace(info={"subtask_rewards": {n: jnp.asarray(r) for n, r in zip(self.subtask_names, SUB)}})

  def reset(self, rng):
    return self._sub(super().reset(rng))

  def step(self, state, action):
    return self._sub(super().step(state, action))


def three_rollout(**kw):
  env = ThreeEnv([0.0, 0.0, 0.0, 0.0])
  cfg = TrainConfig(tau=TAU, envs=4, episode_length=20, windows_per_iter=4, num_minibatches=1, worker_hidden=(8,),
                    manager_hidden=(8,), normalize_obs=False, **kw)
  trainer = make_trainer(env, cfg)
  ts = trainer.init(jax.random.PRNGKey(0))
  rollout = jax.jit(trainer.rollout, static_argnames=("deterministic", "windows"))
  _, wb, mb = rollout(ts.worker_params, ts.manager_params, ts.normalizer, ts.runner, jax.random.PRNGKey(1),
                      bias=(ts.alpha_bias, ts.bias_after))
  return trainer, ts, wb, mb


def test_dirichlet_weights_hold_in_a_window_lie_on_the_simplex_and_blend_as_a_dot_product():
  trainer, _, wb, mb = three_rollout(mode="hierarchical", manager_reward="blended")
  w = np.asarray(wb.weights)  # [T, B, K]
  assert w.shape == (20, 4, 3) and np.asarray(mb.alpha).shape == (4, 4, 3)  # the manager's action: K weights
  assert (w > 0).all()
  np.testing.assert_allclose(w.sum(-1), 1.0, rtol=1e-6)
  windows = w.reshape(4, TAU, 4, 3)
  np.testing.assert_array_equal(windows, np.broadcast_to(windows[:, :1], windows.shape))  # constant in a window
  np.testing.assert_allclose(windows[:, 0], np.asarray(mb.alpha), rtol=1e-6)  # the manager's own draw
  assert len(np.unique(np.asarray(mb.alpha)[..., 0])) == 16  # a fresh draw every decision
  np.testing.assert_allclose(np.asarray(wb.reward), w @ SUB, rtol=1e-6)  # eq. 17 for K rewards
  np.testing.assert_allclose(np.asarray(mb.reward), (w @ SUB).reshape(4, TAU, 4).sum(1), rtol=1e-5)
  assert trainer.env.observation_size + 3 == trainer.worker.init(jax.random.PRNGKey(0))["actor"]["params"][
      "MLP_0"]["Dense_0"]["kernel"].shape[0]  # the worker sees all K weights


def test_a_hard_choice_over_k_subtasks_is_one_hot():
  _, _, wb, mb = three_rollout(mode="hierarchical", manager_action="choice")
  index = np.asarray(mb.alpha)
  assert index.shape == (4, 4) and np.issubdtype(index.dtype, np.integer)
  w = np.asarray(wb.weights).reshape(4, TAU, 4, 3)
  np.testing.assert_array_equal(w, np.broadcast_to(np.eye(3)[index][:, None], w.shape))
  assert len(np.unique(index)) > 1  # an untrained manager picks more than one sub-task


def test_the_bias_moves_weight_to_later_subtasks_after_n_steps():
  _, _, wb, mb = three_rollout(mode="hierarchical", alpha_bias=0.5, bias_after=10)
  w = np.asarray(wb.weights)
  raw = np.repeat(np.asarray(mb.alpha), TAU, axis=0)
  np.testing.assert_allclose(w[:10], raw[:10], rtol=1e-6)
  cdf, raw_cdf = np.cumsum(w[10:], -1), np.cumsum(raw[10:], -1)
  np.testing.assert_allclose(cdf[..., :2], np.maximum(raw_cdf[..., :2] - 0.5, 0), atol=1e-6)  # F'_k = max(F_k - b, 0)
  np.testing.assert_allclose(w.sum(-1), 1.0, rtol=1e-6)
  assert (w[10:, :, 2] > raw[10:, :, 2]).all()  # the last sub-task gains what the others give up


def test_biased_weights_by_hand_and_for_two_subtasks_the_papers_alpha():
  w = jnp.array([[0.6, 0.3, 0.1], [0.2, 0.7, 0.1]])
  np.testing.assert_allclose(rewards.biased_weights(w, jnp.array([100, 100]), 100, 0.5),
                             [[0.1, 0.3, 0.6], [0.0, 0.4, 0.6]], atol=1e-6)
  np.testing.assert_array_equal(rewards.biased_weights(w, jnp.array([99, 99]), 100, 0.5), w)
  alpha = jnp.linspace(0.0, 1.0, 11)
  two = rewards.biased_weights(rewards.alpha_to_weights(alpha), jnp.full(11, 200), 100, 0.3)
  np.testing.assert_allclose(two[:, 0], rewards.biased_alpha(alpha, 200, 100, 0.3), atol=1e-7)


def test_dirichlet_log_prob_and_entropy_are_the_distributions_and_for_two_the_beta():
  c = jnp.array([1.5, 2.0, 4.0])
  w = jnp.array([0.2, 0.3, 0.5])
  np.testing.assert_allclose(networks.dirichlet_log_prob(w, c), scipy.stats.dirichlet.logpdf(np.asarray(w), c), rtol=1e-5)
  np.testing.assert_allclose(networks.dirichlet_entropy(c), scipy.stats.dirichlet.entropy(c), rtol=1e-5)
  a, b, x = 1.7, 3.2, 0.35
  np.testing.assert_allclose(networks.dirichlet_log_prob(jnp.array([x, 1 - x]), jnp.array([a, b])),
                             networks.beta_log_prob(x, a, b), rtol=1e-5)
  np.testing.assert_allclose(networks.dirichlet_entropy(jnp.array([a, b])), networks.beta_entropy(a, b), rtol=1e-5)


@pytest.mark.parametrize("schedule, expected", [
    ("constant", lambda p: np.full(p.shape + (3,), 1 / 3)),
    ("linear", lambda p: np.maximum(1 - np.abs(p[:, None] * 2 - np.arange(3)), 0))])
def test_flat_schedules_over_three_subtasks(schedule, expected):
  _, _, wb, _ = three_rollout(mode="flat", flat_reward="blended", flat_alpha_schedule=schedule)
  progress = np.arange(20) / 20
  np.testing.assert_allclose(np.asarray(wb.weights)[:, 1], expected(progress), atol=1e-6)
  np.testing.assert_allclose(np.asarray(wb.reward)[:, 1], expected(progress) @ SUB, rtol=1e-6)


def test_an_iteration_over_three_subtasks_trains_logs_each_weight_and_acts():
  trainer, ts, _, _ = three_rollout(mode="hierarchical", manager_reward="blended")
  ts, metrics = jax.jit(trainer.iteration)(ts)
  weights = [float(metrics[f"weight_{n}"]) for n in ThreeEnv.subtask_names]
  np.testing.assert_allclose(sum(weights), 1.0, rtol=1e-5)
  assert all(np.isfinite(float(v)) for k, v in metrics.items() if k.endswith("_loss"))
  policy = policy_factory(trainer)(policy_params(ts))
  state = jax.vmap(trainer.env.reset)(jax.random.split(jax.random.PRNGKey(0), 4))
  action, carry = policy(state.obs, jax.random.PRNGKey(0), None)
  assert action.shape == (4, 1) and carry.weights.shape == (4, 3)
  np.testing.assert_allclose(np.asarray(carry.weights).sum(-1), 1.0, rtol=1e-6)


def test_a_flat_run_on_one_subtask_is_paid_its_reward_alone():
  _, _, wb, _ = three_rollout(mode="flat", flat_reward="blended", flat_subtask="b")
  np.testing.assert_array_equal(np.asarray(wb.weights), np.broadcast_to([0.0, 1.0, 0.0], wb.weights.shape))
  np.testing.assert_allclose(np.asarray(wb.reward), SUB[1])
  with pytest.raises(ValueError, match="flat_subtask='d' is invalid: must be one of a, b, c"):
    three_rollout(mode="flat", flat_reward="blended", flat_subtask="d")
  with pytest.raises(ValueError, match="flat_subtask"):
    TrainConfig(flat_subtask="a").validate()  # hierarchical: only a flat blended run trains on one sub-task


def test_frozen_skills_over_three_subtasks_act_as_the_one_the_manager_picks():
  """Klimek et al. over K skills: a categorical manager picks sub-task i, and the worker acts as skill i."""
  from hrl_mjx.skills import Skill, switch_worker

  skills = []
  for i, name in enumerate(ThreeEnv.subtask_names):
    trainer, ts, _, _ = three_rollout(mode="flat", flat_reward="blended", flat_subtask=name, seed=i)
    skills.append(Skill(trainer.worker, trainer.cfg, {"params": ts.worker_params, "normalizer": ts.normalizer}))
  worker = switch_worker(*skills)
  obs = jnp.tile(jnp.array([[1.0, 0.0, 1.0]]), (3, 1))
  chosen = worker.mode(worker.dist(worker.init(None), jnp.concatenate([obs, jnp.eye(3)], -1)))
  for i, skill in enumerate(skills):  # row i picked sub-task i: skill i's mean action on its own one-hot input
    x = jnp.concatenate([obs[i:i + 1], jax.nn.one_hot(jnp.array([i]), 3)], -1)
    np.testing.assert_allclose(chosen[i], skill.level.mode(skill.level.dist(skill.params["params"], x))[0], rtol=1e-6)
  assert len({float(a[0]) for a in chosen}) == 3  # three different skills, three different actions

  env = ThreeEnv([0.0, 0.0, 0.0, 0.0])
  cfg = TrainConfig(tau=TAU, envs=4, episode_length=20, windows_per_iter=4, num_minibatches=1, worker_hidden=(8,),
                    manager_hidden=(8,), normalize_obs=False, manager_action="choice", skill_runs=("x", "y", "z"))
  trainer = make_trainer(env, cfg, worker=worker)
  ts = trainer.init(jax.random.PRNGKey(0))
  ts2, metrics = jax.jit(trainer.iteration)(ts)
  assert np.isfinite(float(metrics["manager_policy_loss"]))
  jax.tree.map(np.testing.assert_array_equal, ts2.worker_params, ts.worker_params)  # the skills stay frozen
