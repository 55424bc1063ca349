"""GAE (eq. 11) against a plain Python loop; the PPO loss (eq. 14) against values worked out by hand."""

import jax.numpy as jnp
import numpy as np
import pytest

from hrl_mjx.agents import networks, ppo


def gae_reference(rewards, values, next_values, terminations, dones, gamma, lam):
  """Plain Python loop, one env at a time (CleanRL's test style)."""
  T, B = rewards.shape
  adv = np.zeros((T, B))
  for b in range(B):
    last = 0.0
    for t in reversed(range(T)):
      delta = rewards[t, b] + gamma * next_values[t, b] * (1 - terminations[t, b]) - values[t, b]
      last = delta + gamma * lam * (1 - dones[t, b]) * last
      adv[t, b] = last
  return adv, adv + values


def test_gae_matches_python_loop():
  rng = np.random.default_rng(0)
  T, B = 12, 5
  rewards, values, next_values = (rng.normal(size=(T, B)) for _ in range(3))
  terminations = (rng.random((T, B)) < 0.1).astype(np.float32)
  timeouts = (rng.random((T, B)) < 0.1).astype(np.float32)
  dones = np.maximum(terminations, timeouts)
  adv, ret = ppo.compute_gae(*(jnp.asarray(x, jnp.float32) for x in (rewards, values, next_values, terminations, dones)),
                             gamma=0.97, lam=0.9)
  ref_adv, ref_ret = gae_reference(rewards, values, next_values, terminations, dones, 0.97, 0.9)
  np.testing.assert_allclose(adv, ref_adv, rtol=1e-5, atol=1e-5)
  np.testing.assert_allclose(ret, ref_ret, rtol=1e-5, atol=1e-5)


def test_gae_bootstraps_timeouts_but_not_terminations():
  ones = jnp.ones((1, 2))
  # Env 0 times out (bootstrap from V(s') = 10), env 1 terminates (no bootstrap).
  adv, _ = ppo.compute_gae(ones, jnp.zeros((1, 2)), 10 * ones, jnp.array([[0.0, 1.0]]), ones, 0.5, 0.9)
  np.testing.assert_allclose(adv, [[1 + 0.5 * 10, 1.0]])


def test_gae_two_steps_by_hand():
  # T=2, one env, no dones: delta1 = 1 + 0.5*3 - 2 = 0.5, delta0 = 0 + 0.5*2 - 1 = 0, A0 = 0 + 0.5*0.8*0.5
  adv, ret = ppo.compute_gae(jnp.array([[0.0], [1.0]]), jnp.array([[1.0], [2.0]]), jnp.array([[2.0], [3.0]]),
                             jnp.zeros((2, 1)), jnp.zeros((2, 1)), 0.5, 0.8)
  np.testing.assert_allclose(adv[:, 0], [0.2, 0.5], rtol=1e-6)
  np.testing.assert_allclose(ret[:, 0], [1.2, 2.5], rtol=1e-6)


def test_ppo_loss_by_hand():
  # ratios e^0.5 = 1.6487 (clipped to 1.2 for A = +1) and e^-0.5 = 0.6065 (clipped to 0.8 for A = -1:
  # min(-0.6065, -0.8) = -0.8); the third entry is masked out.
  log_prob = jnp.array([0.5, -0.5, 3.0])
  old = jnp.zeros(3)
  adv = jnp.array([1.0, -1.0, 100.0])
  value, returns = jnp.array([1.0, 2.0, 0.0]), jnp.array([0.0, 0.0, 50.0])
  entropy, mask = jnp.array([1.0, 3.0, 9.0]), jnp.array([1.0, 1.0, 0.0])
  t = ppo.ppo_loss(log_prob, old, adv, value, value, returns, entropy, mask, clip_eps=0.2, vf_coef=0.5, ent_coef=0.1)
  policy = -(1.2 + -0.8) / 2
  value_loss = 0.5 * (1.0 + 4.0) / 2
  assert float(t.policy_loss) == pytest.approx(policy, abs=1e-6)
  assert float(t.value_loss) == pytest.approx(value_loss, abs=1e-6)
  assert float(t.entropy) == pytest.approx(2.0)
  assert float(t.total_loss) == pytest.approx(policy + 0.5 * value_loss - 0.1 * 2.0, abs=1e-6)
  assert float(t.clip_frac) == pytest.approx(1.0)
  kl = ((np.exp(0.5) - 1 - 0.5) + (np.exp(-0.5) - 1 + 0.5)) / 2
  assert float(t.approx_kl) == pytest.approx(kl, rel=1e-5)


def test_value_clipping_by_hand():
  # old 0, new 1, return 3, clip 0.5: max((1-3)^2, (0.5-3)^2) = 6.25
  t = ppo.ppo_loss(jnp.zeros(1), jnp.zeros(1), jnp.zeros(1), jnp.ones(1), jnp.zeros(1), jnp.full(1, 3.0),
                   jnp.zeros(1), jnp.ones(1), 0.2, 1.0, 0.0, value_clip=0.5)
  assert float(t.value_loss) == pytest.approx(0.5 * 6.25)


def test_beta_log_prob_and_entropy_match_scipy():
  from scipy import stats
  a, b, x = jnp.array([1.5, 3.0]), jnp.array([2.5, 1.2]), jnp.array([0.3, 0.9])
  np.testing.assert_allclose(networks.beta_log_prob(x, a, b), stats.beta.logpdf(x, a, b), rtol=1e-5)
  np.testing.assert_allclose(networks.beta_entropy(a, b), stats.beta.entropy(a, b), rtol=1e-5)


def test_gaussian_log_prob_matches_scipy():
  from scipy import stats
  mean, log_std, x = jnp.array([[0.1, -0.2]]), jnp.array([[-0.5, 0.3]]), jnp.array([[0.4, 0.0]])
  expected = stats.norm.logpdf(x, mean, np.exp(log_std)).sum(-1)
  np.testing.assert_allclose(networks.gaussian_log_prob(x, mean, log_std), expected, rtol=1e-5)
  np.testing.assert_allclose(networks.gaussian_entropy(log_std), stats.norm.entropy(0, np.exp(log_std)).sum(-1), rtol=1e-5)


@pytest.mark.parametrize("bound", ["linear", "tanh"])
def test_worker_mean_bound(bound):
  """algo.worker_mean=tanh keeps the trainer's worker mean inside the action box, however large the
  net's output; linear leaves it free."""
  import jax

  from hrl_mjx.config import TrainConfig
  from hrl_mjx.trainer import make_trainer
  from toy_env import CountingEnv

  cfg = TrainConfig(tau=5, envs=2, episode_length=20, windows_per_iter=2, num_minibatches=1, mode="flat",
                    worker_hidden=(8,), worker_mean=bound)
  worker = make_trainer(CountingEnv([0.0, 0.0]), cfg).worker
  params = jax.tree.map(lambda x: 50.0 * x, worker.init(jax.random.PRNGKey(0)))  # a net far from init
  mean, _ = worker.dist(params, 10.0 * jax.random.normal(jax.random.PRNGKey(1), (256, 3)))
  peak = float(jnp.abs(mean).max())
  assert peak <= 1.0 if bound == "tanh" else peak > 1.0


@pytest.mark.parametrize("sunk, acts_at, entropy_grad", [(-4.0, -1.5, 0.0), (-1.5 - 1e-3, -1.5, 0.0), (-1.0, -1.0, 1.0)])
def test_log_std_min_floors_the_trainers_worker_and_stops_the_entropy_gradient_below_it(sunk, acts_at, entropy_grad):
  """algo.log_std_min=-1.5: a worker whose log std parameter sank below the floor acts, and is scored,
  at the floor, and the entropy bonus no longer pushes on it; above the floor nothing changes."""
  import jax

  from hrl_mjx.config import TrainConfig
  from hrl_mjx.trainer import make_trainer
  from toy_env import CountingEnv

  cfg = dict(tau=5, envs=2, episode_length=20, windows_per_iter=2, num_minibatches=1, mode="flat", worker_hidden=(8,))
  worker = make_trainer(CountingEnv([0.0, 0.0]), TrainConfig(**cfg, log_std_min=-1.5)).worker
  unfloored = make_trainer(CountingEnv([0.0, 0.0]), TrainConfig(**cfg)).worker
  obs = jax.random.normal(jax.random.PRNGKey(1), (1, 3))

  def with_log_std(ls):
    params = worker.init(jax.random.PRNGKey(0))
    params["actor"]["params"]["log_std"] = jnp.full_like(params["actor"]["params"]["log_std"], ls)
    return params

  np.testing.assert_allclose(worker.dist(with_log_std(sunk), obs)[1], acts_at, rtol=1e-6)
  np.testing.assert_allclose(unfloored.dist(with_log_std(sunk), obs)[1], sunk, rtol=1e-6)
  draws = jax.vmap(lambda k: worker.sample(k, worker.dist(with_log_std(sunk), obs)))(jax.random.split(jax.random.PRNGKey(2), 4000))
  np.testing.assert_allclose(np.std(np.asarray(draws)), np.exp(acts_at), rtol=0.06)
  grad = jax.grad(lambda ls: worker.entropy(worker.dist(with_log_std(ls), obs)).sum())(jnp.float32(sunk))
  np.testing.assert_allclose(grad, entropy_grad * worker.dist(with_log_std(sunk), obs)[1].size)


@pytest.mark.parametrize("schedule", ["constant", "linear"])
def test_lr_schedule_scales_each_update(schedule):
  """algo.lr_schedule=linear: update k of U (U = iterations * epochs * minibatches) is the constant
  schedule's update times 1 - k / U, so the last ones are close to 0; constant leaves them alone."""
  import jax

  from hrl_mjx.config import TrainConfig
  from hrl_mjx.trainer import _optimizer

  cfg = TrainConfig(tau=5, envs=4, episode_length=20, windows_per_iter=2, num_minibatches=2, epochs=3,
                    total_steps=4 * 10 * 5, max_grad_norm=1.0, lr_schedule=schedule)
  updates = cfg.num_iterations * cfg.epochs * cfg.num_minibatches
  assert updates == 5 * 3 * 2
  tx, params = _optimizer(cfg, 0.1), {"w": jnp.zeros(3)}
  state, grad, steps = tx.init(params), {"w": jnp.array([0.5, -2.0, 3.0])}, []
  for _ in range(updates):
    u, state = jax.jit(tx.update)(grad, state, params)
    steps.append(np.asarray(u["w"]))
  steps = np.stack(steps)
  scale = 1.0 - np.arange(updates) / updates if schedule == "linear" else np.ones(updates)
  # A constant gradient: Adam's step is -lr * sign(g) (to its epsilon), whatever the clipping.
  np.testing.assert_allclose(steps, -0.1 * np.sign(grad["w"]) * scale[:, None], rtol=1e-4, atol=1e-7)
