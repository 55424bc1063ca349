"""The rollout nest: manager decisions only at multiples of tau, alpha constant in each window,
eq. 17 exactly, and episodes that end inside a window masked and reset at the next boundary."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from hrl_mjx import rewards
from hrl_mjx.config import TrainConfig
from hrl_mjx.rollout import init_runner, normalize
from hrl_mjx.trainer import make_trainer

from toy_env import CountingEnv

TAU = 5


def toy_rollout(mode="flat", windows=4, **kw):
  # env 0 terminates after 7 steps (inside window 2), env 1 never, env 2 after 10 (a window end).
  env = CountingEnv([7.0, 0.0, 10.0, 0.0])
  cfg = TrainConfig(tau=TAU, envs=4, episode_length=20, windows_per_iter=windows, num_minibatches=1,
                    mode=mode, worker_hidden=(8,), manager_hidden=(8,), normalize_obs=False, **kw)
  trainer = make_trainer(env, cfg)
  ts = trainer.init(jax.random.PRNGKey(0))
  # Pin each env's termination step: reset keys carry the env index (see CountingEnv.reset).
  keys = jnp.stack([jnp.array([i, 0], jnp.uint32) for i in range(4)])
  runner = init_runner(env, cfg, jax.random.PRNGKey(0)).replace(env_state=jax.vmap(env.reset)(keys))
  rollout = jax.jit(trainer.rollout, static_argnames=("deterministic", "windows"))
  _, wb, mb = rollout(ts.worker_params, ts.manager_params, ts.normalizer, runner, jax.random.PRNGKey(1),
                      bias=(ts.alpha_bias, ts.bias_after))  # as the trainer passes it: traced, from the state
  return cfg, wb, mb


def test_episode_ending_inside_window_is_masked_then_reset_at_boundary():
  _, wb, _ = toy_rollout()
  counts = np.asarray(wb.obs[:, :, 0])  # steps since reset, seen at each step's start
  mask = np.asarray(wb.mask)
  # env 0: live for steps 0..6, terminates at step 6 (7th step), frozen at 7, 8, 9, reset at 10.
  np.testing.assert_array_equal(mask[:10, 0], [1] * 7 + [0] * 3)
  np.testing.assert_array_equal(counts[:10, 0], [0, 1, 2, 3, 4, 5, 6, 7, 7, 7])
  assert counts[10, 0] == 0 and mask[10, 0] == 1  # a fresh episode from the next window
  assert np.asarray(wb.termination)[6, 0] == 1 and np.asarray(wb.done)[6, 0] == 1
  np.testing.assert_array_equal(np.asarray(wb.done)[7:10, 0], 1)  # masked steps cut the GAE recursion
  # env 2 terminates exactly at a window end: nothing masked, reset at step 10.
  np.testing.assert_array_equal(mask[:10, 2], 1)
  assert counts[10, 2] == 0 and np.asarray(wb.termination)[9, 2] == 1
  # env 1 never terminates but times out at episode_length = 20 (the end of window 4).
  np.testing.assert_array_equal(counts[:, 1], np.arange(20))
  assert np.asarray(wb.done)[19, 1] == 1 and np.asarray(wb.termination)[19, 1] == 0
  # A frozen env collects no reward.
  assert np.asarray(wb.reward)[7:10, 0].sum() == 0


def test_manager_acts_only_at_multiples_of_tau():
  _, wb, mb = toy_rollout(mode="hierarchical")
  alpha = np.asarray(wb.alpha).reshape(4, TAU, 4)
  assert mb.alpha.shape == (4, 4)  # one decision per window per env
  np.testing.assert_array_equal(alpha, np.broadcast_to(alpha[:, :1], alpha.shape))  # constant in a window
  np.testing.assert_allclose(alpha[:, 0], np.asarray(mb.alpha), rtol=1e-6)  # the manager's own sample
  assert len(np.unique(np.asarray(mb.alpha))) == mb.alpha.size  # a fresh sample each decision
  np.testing.assert_array_equal(np.asarray(mb.obs), np.asarray(wb.obs)[::TAU])  # decided at t = 0, tau, 2tau...
  # The window reward sums its live steps' rewards; env 0's window 2 has 2 live steps.
  np.testing.assert_allclose(np.asarray(mb.reward)[1], [2, 5, 5, 5])


def test_manager_reward_blended_sums_eq17():
  _, wb, mb = toy_rollout(mode="hierarchical", manager_reward="blended")
  blended = (np.asarray(wb.reward) * np.asarray(wb.mask)).reshape(4, TAU, 4).sum(1)
  np.testing.assert_allclose(np.asarray(mb.reward), blended, rtol=1e-6)


def test_bias_applies_after_n_env_steps():
  _, wb, mb = toy_rollout(mode="hierarchical", alpha_bias=0.5, bias_after=10)
  alpha = np.asarray(wb.alpha)
  raw = np.repeat(np.asarray(mb.alpha), TAU, axis=0)
  np.testing.assert_allclose(alpha[:10, 1], raw[:10, 1], rtol=1e-6)
  np.testing.assert_allclose(alpha[10:, 1], np.maximum(raw[10:, 1] - 0.5, 0), rtol=1e-6)


def test_plain_and_biased_runs_share_one_program():
  """b and N are data in the TrainState: experiments 1 and 2 at one tau compile to the same program."""
  env = CountingEnv([0.0, 0.0])
  texts = []
  for bias, after in ((0.0, 100), (0.5, 10)):
    cfg = TrainConfig(tau=TAU, envs=2, episode_length=20, windows_per_iter=2, num_minibatches=1, mode="hierarchical",
                      worker_hidden=(8,), manager_hidden=(8,), alpha_bias=bias, bias_after=after)
    trainer = make_trainer(env, cfg)
    ts = trainer.init(jax.random.PRNGKey(0))
    assert (float(ts.alpha_bias), int(ts.bias_after)) == (bias, after)
    texts.append(jax.jit(trainer.iteration).lower(ts).as_text())
  assert texts[0] == texts[1]


def test_evaluate_with_a_traced_sample_flag_plays_both_kinds_of_episode_as_the_static_flag_does():
  """hrl_mjx.evaluate passes `sample` traced, so deterministic and sampled evaluations are one program: each
  value must give exactly the episodes of its own static program (modes, or draws with the split key)."""
  env = CountingEnv([0.0, 0.0])
  cfg = TrainConfig(tau=TAU, envs=2, episode_length=20, windows_per_iter=2, num_minibatches=1, mode="hierarchical",
                    worker_hidden=(8,), manager_hidden=(8,))
  trainer = make_trainer(env, cfg)
  ts, key = trainer.init(jax.random.PRNGKey(0)), jax.random.PRNGKey(3)
  static = jax.jit(trainer.evaluate, static_argnums=(2, 3, 4))
  traced = jax.jit(trainer.evaluate, static_argnums=(2, 3))
  runs = {}
  for sample in (False, True):
    a, b = static(ts, key, 3, False, sample), traced(ts, key, 3, False, jnp.asarray(sample))
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
      np.testing.assert_array_equal(x, y)
    runs[sample] = a
  assert np.abs(np.asarray(runs[True][0].alpha) - np.asarray(runs[False][0].alpha)).max() > 1e-3  # draws differ


def test_obs_std_floor_and_clip():
  """obs_std_min floors the normaliser's std; obs_clip bounds what the networks see; obs_abs_max
  reports the unclipped extreme (features 2 and 3 are constants: std 0 before the floor)."""
  env = CountingEnv([0.0, 0.0])
  cfg = TrainConfig(tau=TAU, envs=2, episode_length=20, windows_per_iter=2, num_minibatches=1, mode="flat",
                    worker_hidden=(8,), obs_clip=0.5, obs_std_min=0.25)
  trainer = make_trainer(env, cfg)
  ts, metrics = jax.jit(trainer.iteration)(trainer.init(jax.random.PRNGKey(0)))
  std = np.asarray(ts.normalizer.std)
  assert std.min() == pytest.approx(0.25) and std[0] > 0.25  # the floor binds on the constants only
  seen = np.asarray(normalize(cfg, ts.normalizer, jnp.array([[100.0, -100.0, 1.0]])))
  np.testing.assert_allclose(seen[0, :2], [0.5, -0.5])
  assert float(metrics["obs_abs_max"]) > 0.5  # counts up to 9 under the initial (0, 1) statistics


@pytest.mark.parametrize("schedule, expected", [("constant", lambda t: np.full_like(t, 0.3)),
                                                ("linear", lambda t: 1 - t / 20)])
def test_flat_alpha_schedules(schedule, expected):
  _, wb, _ = toy_rollout(flat_reward="blended", flat_alpha=0.3, flat_alpha_schedule=schedule)
  t = np.asarray(wb.obs[:, 1, 0])  # env 1 never terminates: t = step index
  np.testing.assert_allclose(np.asarray(wb.alpha)[:, 1], expected(t), rtol=1e-6)
  np.testing.assert_allclose(np.asarray(wb.reward)[:, 1], rewards.blend_rewards(expected(t), -1.0, 1.0), rtol=1e-6)


def test_grasp_rollout_reward_is_eq17_exactly(trained):
  """The worker's reward in sampled (training-like) episodes of the shared TINY run is eq. 17 of its two
  sub-task rewards. hrl_mjx.evaluate's own program (sample traced), so the test_cli evaluation compiled it."""
  from hrl_mjx.evaluate import load_run

  trainer, state, _ = load_run(trained)
  run = jax.jit(trainer.evaluate, static_argnums=(2, 3))
  wb, _ = run(state, jax.random.PRNGKey(2), 3, False, jnp.asarray(True))
  sub = np.stack([np.asarray(wb.info["subtask_rewards"][k]) for k in trainer.env.subtask_names], -1)  # by name
  alpha = np.asarray(wb.alpha)
  tau, steps = trainer.cfg.tau, alpha.shape[0]
  assert alpha.shape == (trainer.cfg.episode_length, 3) and steps % tau == 0
  # Equal up to float rounding (XLA may fuse the multiply-adds).
  np.testing.assert_allclose(np.asarray(wb.reward), np.asarray(rewards.blend_rewards(alpha, sub[..., 0], sub[..., 1])),
                             rtol=1e-6, atol=1e-7)
  np.testing.assert_allclose(sub[..., 0], -np.asarray(wb.info["hand_object_dist"]), rtol=1e-6)
  assert np.all((alpha >= 0) & (alpha <= 1)) and np.ptp(alpha) > 1e-3  # sampled: the windows' draws differ
  windows = alpha.reshape(steps // tau, tau, 3)
  np.testing.assert_array_equal(windows, np.broadcast_to(windows[:, :1], windows.shape))  # one alpha per window


def test_init_outside_jit_shares_its_costly_program_between_learning_rates_and_biases():
  """trainer.start (the envs' first states, fresh parameters) lowers to the same program for configs that differ
  only in the learning rates and the bias, which jit(init) holds as constants; init outside jit gives exactly
  jit(init)'s state, with each config's own rates and bias in it."""
  env = CountingEnv([7.0, 0.0])
  base = TrainConfig(tau=TAU, envs=2, episode_length=20, windows_per_iter=2, num_minibatches=1, mode="hierarchical",
                     worker_hidden=(8,), manager_hidden=(8,))
  other = dataclasses.replace(base, lr=1e-4, manager_lr=2e-4, alpha_bias=0.5, bias_after=6)
  key = jax.random.PRNGKey(0)
  a, b = make_trainer(env, base), make_trainer(env, other)
  assert a.start.lower(key).as_text() == b.start.lower(key).as_text()
  assert jax.jit(a.init).lower(key).as_text() != jax.jit(b.init).lower(key).as_text()
  data = lambda x: jax.random.key_data(x) if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key) else x  # noqa: E731
  for trainer, cfg in ((a, base), (b, other)):
    eager, jitted = trainer.init(key), jax.jit(trainer.init)(key)
    assert jax.tree.structure(eager) == jax.tree.structure(jitted)
    for x, y in zip(jax.tree.leaves(eager), jax.tree.leaves(jitted)):
      assert x.dtype == y.dtype and not getattr(x, "weak_type", False)
      np.testing.assert_array_equal(data(x), data(y))
    assert float(eager.alpha_bias) == cfg.alpha_bias and int(eager.bias_after) == cfg.bias_after
    assert float(optax.tree_utils.tree_get(eager.worker_opt, "learning_rate")) == pytest.approx(cfg.lr)
    assert float(optax.tree_utils.tree_get(eager.manager_opt, "learning_rate")) == pytest.approx(cfg.manager_lr)


def test_flat_mode_trains_any_brax_env():
  env = CountingEnv([0.0, 0.0, 0.0, 0.0])
  cfg = TrainConfig(tau=TAU, envs=4, episode_length=20, windows_per_iter=4, num_minibatches=2, mode="flat",
                    worker_hidden=(8,))
  trainer = make_trainer(env, cfg)
  ts = trainer.init(jax.random.PRNGKey(0))
  ts2, metrics = jax.jit(trainer.iteration)(ts)
  assert int(ts2.iteration) == 1 and float(metrics["episodes"]) == 4
  assert float(metrics["episode_return"]) == 20.0  # 20 steps of reward 1
  changed = jax.tree.map(lambda a, b: bool(jnp.any(a != b)), ts.worker_params, ts2.worker_params)
  assert all(jax.tree.leaves(changed))


def test_train_vmaps_over_seeds():
  """`train(key)` is pure: vmapped over two seeds it runs both, and the seeds give different runs."""
  env = CountingEnv([3.0, 0.0, 0.0, 5.0])
  cfg = TrainConfig(tau=TAU, envs=4, episode_length=20, windows_per_iter=2, num_minibatches=2, mode="hierarchical",
                    total_steps=3 * 40, worker_hidden=(8,), manager_hidden=(8,))
  trainer = make_trainer(env, cfg)
  states, metrics = jax.jit(jax.vmap(trainer.train))(jax.random.split(jax.random.PRNGKey(0), 2))
  assert metrics["alpha_mean"].shape == (2, 3) and np.all(np.asarray(states.iteration) == 3)
  w = jax.tree.leaves(states.worker_params)[0]
  assert not np.allclose(w[0], w[1])


def test_lr_schedule_counts_every_update_of_a_run():
  """lr_schedule=linear inside the trainer: each iteration advances both levels' schedule by
  epochs * minibatches updates, so the run's last update is the schedule's last, with the rate at 0 after it."""
  import optax

  env = CountingEnv([3.0, 0.0, 0.0, 5.0])
  cfg = TrainConfig(tau=TAU, envs=4, episode_length=20, windows_per_iter=2, num_minibatches=2, epochs=3,
                    mode="hierarchical", total_steps=3 * 40, lr_schedule="linear", worker_hidden=(8,),
                    manager_hidden=(8,))
  trainer = make_trainer(env, cfg)
  ts = trainer.init(jax.random.PRNGKey(0))

  def counts(opt_state):
    is_sched = lambda x: isinstance(x, optax.ScaleByScheduleState)  # noqa: E731
    return [int(s.count) for s in jax.tree.leaves(opt_state, is_leaf=is_sched) if is_sched(s)]

  step = jax.jit(trainer.iteration)
  for done in range(1, cfg.num_iterations + 1):
    ts, _ = step(ts)
    assert counts(ts.worker_opt) == counts(ts.manager_opt) == [done * cfg.epochs * cfg.num_minibatches]
  # The schedule is spent: one iteration past total_steps moves no parameter of either level.
  after, _ = step(ts)
  for a, b in zip(jax.tree.leaves((ts.worker_params, ts.manager_params)),
                  jax.tree.leaves((after.worker_params, after.manager_params))):
    np.testing.assert_array_equal(a, b)


def test_episode_alpha_is_per_episode_across_iterations():
  """episode_alpha_{mean,start,end} follow each episode through the iterations that cut it: here an
  iteration is 10 steps and env 1's episode is 20, so it spans two rollouts."""
  from hrl_mjx.trainer import episode_metrics

  env = CountingEnv([7.0, 0.0, 10.0, 0.0])
  cfg = TrainConfig(tau=TAU, envs=4, episode_length=20, windows_per_iter=2, num_minibatches=1, mode="hierarchical",
                    worker_hidden=(8,), manager_hidden=(8,), normalize_obs=False)
  trainer = make_trainer(env, cfg)
  ts = trainer.init(jax.random.PRNGKey(0))
  keys = jnp.stack([jnp.array([i, 0], jnp.uint32) for i in range(4)])
  runner = init_runner(env, cfg, jax.random.PRNGKey(0)).replace(env_state=jax.vmap(env.reset)(keys))
  rollout = jax.jit(trainer.rollout)
  runner, wb1, _ = rollout(ts.worker_params, ts.manager_params, ts.normalizer, runner, jax.random.PRNGKey(1))
  _, wb2, _ = rollout(ts.worker_params, ts.manager_params, ts.normalizer, runner, jax.random.PRNGKey(2))
  a1, a2 = np.asarray(wb1.alpha), np.asarray(wb2.alpha)
  assert not np.allclose(a1[:, 1].mean(), a2[:, 1].mean())  # the two halves differ: a one-rollout mean is wrong
  m1, m2 = (jax.tree.map(np.asarray, episode_metrics(wb)) for wb in (wb1, wb2))
  # Rollout 1 ends env 0 (steps 0-6) and env 2 (steps 0-9).
  want = np.mean([a1[:7, 0].mean(), a1[:, 2].mean()])
  np.testing.assert_allclose(m1["episode_alpha_mean"], want, rtol=1e-6)
  np.testing.assert_allclose(m1["episode_alpha_start"], a1[0, [0, 2]].mean(), rtol=1e-6)
  np.testing.assert_allclose(m1["episode_alpha_end"], np.mean([a1[6, 0], a1[9, 2]]), rtol=1e-6)
  # Rollout 2 ends envs 1 and 3 (20 steps over both rollouts) and env 0's second episode (its steps 0-6).
  whole = np.concatenate([a1, a2])
  want = np.mean([whole[:, 1].mean(), whole[:, 3].mean(), a2[:7, 0].mean()])
  np.testing.assert_allclose(m2["episode_alpha_mean"], want, rtol=1e-6)
  np.testing.assert_allclose(m2["episode_alpha_start"], np.mean([a1[0, 1], a1[0, 3], a2[0, 0]]), rtol=1e-6)
  np.testing.assert_allclose(m2["episode_alpha_end"], np.mean([a2[9, 1], a2[9, 3], a2[6, 0]]), rtol=1e-6)


def test_train_from_reports_each_iteration_once_under_vmap_and_trains_the_same():
  """on_iteration (a progress bar's tick) is called once per iteration, with its index, also when seeds are
  vmapped; the states trained with it equal those trained without. (The config and the program without ticks are
  those of test_benchmarks' merged exp1/exp2 run: compiled once for both.)"""
  env = CountingEnv([7.0, 0.0])
  cfg = TrainConfig(tau=TAU, envs=2, episode_length=20, windows_per_iter=2, num_minibatches=1, total_steps=80,
                    mode="hierarchical", worker_hidden=(8,), manager_hidden=(8,), manager_reward="blended")
  trainer = make_trainer(env, cfg)
  assert cfg.num_iterations == 4
  states = jax.vmap(trainer.init)(jax.random.split(jax.random.PRNGKey(0), 2))
  seen = []
  ticked, _ = jax.jit(jax.vmap(lambda s: trainer.train_from(s, on_iteration=lambda i: seen.append(int(i)))))(states)
  plain, _ = jax.jit(jax.vmap(trainer.train_from))(states)
  jax.block_until_ready(ticked)
  jax.effects_barrier()
  assert sorted(seen) == [0, 1, 2, 3]
  same = jax.tree.map(lambda a, b: np.array_equal(np.asarray(a), np.asarray(b)), ticked, plain)
  assert all(jax.tree.leaves(same)) and int(ticked.iteration[0]) == 4
