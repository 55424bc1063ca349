"""The pick-and-place task: its target, three named sub-task rewards, placement success, a scripted
pick-and-place that succeeds, and a target that renders."""

import jax
import numpy as np
import pytest

from hrl_mjx import tasks
from hrl_mjx.tasks.grasp.scripted import move_hand

N = 16  # one batch size for every test: reset and step compile once


@pytest.fixture(scope="module")
def pick_place():
  env = tasks.load("pick_place", target_air=0.5)
  return env, jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step))


def sites(env, state, *names):
  return [np.asarray(state.pipeline_state.site_xpos[:, env.mj_model.site(n).id]) for n in names]


def test_a_target_per_episode_observed_and_away_from_the_object(pick_place):
  env, reset, _ = pick_place
  assert env.subtask_names == ("reach", "grasp", "place") and env.observation_size == 33
  state = reset(jax.random.split(jax.random.PRNGKey(3), N))
  target = np.asarray(state.pipeline_state.mocap_pos[:, 0])
  obj, = sites(env, state, "object")
  np.testing.assert_allclose(state.obs[:, -6:-3], target, atol=1e-6)
  np.testing.assert_allclose(state.obs[:, -3:], target - obj, atol=1e-6)
  cfg = env.config
  assert (np.linalg.norm(target[:, :2] - obj[:, :2], axis=-1) >= cfg.target_min_dist).all()
  rest = env._obj_rest_z
  on_table = np.isclose(target[:, 2], rest)
  up = target[~on_table, 2] - rest
  assert 2 < on_table.sum() < N - 2 and ((up >= cfg.target_height[0]) & (up <= cfg.target_height[1])).all()
  assert len(np.unique(target[:, 0])) == N  # drawn per episode


def test_a_scripted_pick_and_place_succeeds_and_only_at_the_target(pick_place):
  """Grasp (above, descend, close, lift), carry to the target, hold: success on every table target (a scripted
  arm sags under the box in the air, where a learned policy aims higher), success exactly where the held box is
  within place_tolerance, the place reward as its formula says; the same grip lifted away is no success."""
  env, reset, step = pick_place
  state = reset(jax.random.split(jax.random.PRNGKey(7), N))
  target = np.asarray(state.pipeline_state.mocap_pos[:, 0])
  obj, = sites(env, state, "object")


  state = move_hand(env, step, state, obj + [0, 0, 0.08], 1.0, 40)
  state = move_hand(env, step, state, obj, 1.0, 20)
  state = move_hand(env, step, state, obj, -1.0, 20)
  state = move_hand(env, step, state, obj + [0, 0, 0.18], -1.0, 30)
  m = state.metrics
  assert (np.asarray(m["grasped"]) == 1).all() and (np.asarray(m["success"]) == 0).all()  # held, not placed
  state = move_hand(env, step, state, np.concatenate([target[:, :2], np.full((N, 1), 0.2)], 1), -1.0, 40)  # carry above the target
  state = move_hand(env, step, state, target, -1.0, 40)
  m = state.metrics
  obj, = sites(env, state, "object")
  d = np.linalg.norm(obj - target, axis=-1)
  table = np.isclose(target[:, 2], env._obj_rest_z)
  assert 2 < table.sum() < N - 2
  assert (d[table] < env.config.place_tolerance).all(), d  # the box set down on its table target, held
  np.testing.assert_array_equal(np.asarray(m["success"]), np.asarray(m["grasped"]) * (d < env.config.place_tolerance))
  assert np.asarray(m["success"])[table].all() and (np.asarray(m["grasped"]) == 1).all()
  place = np.asarray(m["grasped"]) * (1 - np.tanh(env.config.place_scale * d))
  np.testing.assert_allclose(state.info["subtask_rewards"]["place"], place, rtol=1e-4, atol=1e-5)
  assert set(state.info["subtask_rewards"]) == {"reach", "grasp", "place"}


def test_the_target_is_drawn(pick_place):
  from hrl_mjx.render import frames

  env, reset, _ = pick_place
  state = reset(jax.random.split(jax.random.PRNGKey(3), N))
  qpos = np.repeat(np.asarray(state.pipeline_state.qpos)[:1], 2, axis=0)
  mocap = np.array([[[0.30, -0.10, 0.05]], [[0.30, 0.10, 0.05]]])
  try:
    left, right = frames(env.mj_model, qpos, mocap_pos=mocap, width=160, height=120)
  except Exception as e:  # noqa: BLE001
    pytest.skip(f"no OpenGL here: {e}")
  green = lambda f: (f[..., 1].astype(int) - np.maximum(f[..., 0], f[..., 2]).astype(int)) > 60  # noqa: E731
  assert green(left).sum() > 5 and green(right).sum() > 5
  cols = [np.nonzero(green(f))[1].mean() for f in (left, right)]
  assert abs(cols[0] - cols[1]) > 10  # it moves where the target is
  none, = list(frames(env.mj_model, qpos[:1], width=160, height=120))
  assert not np.array_equal(none, left)
