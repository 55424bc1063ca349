"""GraspEnv: shapes, finiteness, reset distribution, collision filtering, rewards in a rollout, NaN."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hrl_mjx import rewards
from hrl_mjx.tasks.grasp import GraspConfig, GraspEnv, default_config
from hrl_mjx.tasks.grasp.env import NUM_ARM_JOINTS, WORKSPACE_LO
from hrl_mjx.tasks.grasp.scripted import move_hand, scripted_action

from conftest import BATCH


def random_rollout(batch_reset, batch_step, action_size, steps, seed=0):
  key = jax.random.PRNGKey(seed)
  state = batch_reset(key)
  states = [state]
  for i in range(steps):
    action = jax.random.uniform(jax.random.fold_in(key, i), (BATCH, action_size), minval=-1, maxval=1)
    state = batch_step(state, action)
    states.append(state)
  return states


@pytest.fixture(scope="module")
def rollout(env, batch_reset, batch_step):
  return random_rollout(batch_reset, batch_step, env.action_size, steps=25)


def test_default_config_is_the_papers_episode():
  cfg = default_config()
  assert cfg.episode_length == 500 and cfg.n_substeps == 4
  assert cfg.c1 < 0 < cfg.c2 and cfg.c3 < 0


def test_shapes_and_finite(env, rollout):
  assert env.observation_size == 24 and env.action_size == 5
  for state in (rollout[0], rollout[-1]):
    assert state.obs.shape == (BATCH, env.observation_size)
    assert state.reward.shape == state.done.shape == (BATCH,)
    assert env.subtask_names == ("reacher", "gripper")  # the order alpha weighs them in (jit sorts a dict's keys)
    assert sorted(state.info["subtask_rewards"]) == sorted(env.subtask_names)  # by name
    assert all(r.shape == (BATCH,) for r in state.info["subtask_rewards"].values())
    for leaf in jax.tree.leaves((state.obs, state.reward, state.metrics, state.info["subtask_rewards"])):
      assert np.all(np.isfinite(leaf))
    for key in ("hand_object_dist", "finger_dist", "object_height", "reached", "grasped", "lifted", "success"):
      assert state.metrics[key].shape == (BATCH,)
  assert float(rollout[-1].done.max()) == 0.0  # no termination without NaN physics


def test_subtask_rewards_in_rollout(env, rollout):
  cfg = env.config
  for state in rollout[1:]:
    m, sub, xpos = state.metrics, state.info["subtask_rewards"], state.pipeline_state.site_xpos
    np.testing.assert_allclose(sub["reacher"], -m["hand_object_dist"], rtol=1e-6)
    hand, obj, ft1, ft2 = (xpos[:, env.mj_model.site(n).id] for n in ("hand", "object", "fingertip1", "fingertip2"))
    np.testing.assert_allclose(np.linalg.norm(hand - obj, axis=-1), m["hand_object_dist"], rtol=1e-5)
    expected = rewards.gripper_reward(hand, obj, ft1, ft2, cfg.c1, cfg.c2, cfg.c3, cfg.reach_eps)
    np.testing.assert_allclose(sub["gripper"], expected, rtol=1e-5, atol=1e-6)


def test_observation_progress_counts_episode(env, rollout):
  np.testing.assert_allclose(rollout[10].obs[:, -1], 10 / env.config.episode_length, rtol=1e-4)


def test_reset_state_matches_a_full_forward(env, batch_reset, batch_step):
  """reset computes only kinematics and collision: what it reports, and the step after it, must be
  those of a full mjx.forward of the same state."""
  from mujoco import mjx

  state = batch_reset(jax.random.PRNGKey(11))
  forward = jax.jit(jax.vmap(lambda d: mjx.forward(env.mjx_model, d)))
  # (forward renormalises the box's quaternion in qpos, by an ulp: keep reset's qpos, so that the
  # two states differ only in the fields that a full forward computes)
  full = state.replace(pipeline_state=forward(state.pipeline_state).replace(qpos=state.pipeline_state.qpos))
  for name in ("site_xpos", "geom_xpos", "xpos"):
    np.testing.assert_array_equal(getattr(state.pipeline_state, name), getattr(full.pipeline_state, name))
  pads = np.concatenate(env._pad_contacts)  # the contacts the grasped metric reads (the box on the table
  # rests at distance ~1e-9 there, where two compiled programs may round differently)
  np.testing.assert_array_equal(state.pipeline_state._impl.contact.dist[:, pads],
                                full.pipeline_state._impl.contact.dist[:, pads])
  assert np.any(np.asarray(full.pipeline_state.qacc) != 0)  # the forward did compute dynamics reset skipped
  action = jax.random.uniform(jax.random.PRNGKey(12), (BATCH, env.action_size), minval=-1, maxval=1)
  a, b = batch_step(state, action), batch_step(full, action)
  for x, y in ((a.obs, b.obs), (a.reward, b.reward), (a.pipeline_state.qpos, b.pipeline_state.qpos),
               (a.pipeline_state.qvel, b.pipeline_state.qvel)):
    np.testing.assert_array_equal(x, y)


def test_reset_region_and_min_distance(env, batch_reset):
  cfg = env.config
  obj_id = env.mj_model.site("object").id
  xy, dist, home = [], [], []
  for i in range(32):  # 256 resets
    s = batch_reset(jax.random.PRNGKey(100 + i))
    xpos = np.asarray(s.pipeline_state.site_xpos)
    xy.append(xpos[:, obj_id, :2])
    dist.append(np.asarray(s.metrics["hand_object_dist"]))
    home.append(np.asarray(s.pipeline_state.qpos[:, :4]))
  xy, dist, home = np.concatenate(xy), np.concatenate(dist), np.concatenate(home)
  assert np.all((xy[:, 0] >= cfg.object_x[0] - 1e-6) & (xy[:, 0] <= cfg.object_x[1] + 1e-6))
  assert np.all((xy[:, 1] >= cfg.object_y[0] - 1e-6) & (xy[:, 1] <= cfg.object_y[1] + 1e-6))
  assert dist.min() >= cfg.min_start_dist - 1e-6
  assert dist.min() < 0.2  # so the `starts` fixture's min_start_dist=0.2 binds (its home starts: test_near_start...)
  assert xy[:, 0].std() > 0.03 and xy[:, 1].std() > 0.05  # actually random over the region
  spread = home - home.mean(0)
  assert np.all(np.abs(spread) <= 2 * cfg.home_noise + 1e-6) and spread.std() > cfg.home_noise / 4


def test_only_pads_object_and_table_can_touch(env, rollout):
  m = env.mj_model
  allowed = {m.geom(n).id for n in ("pad1", "pad2", "object", "table")}
  pairs = np.asarray(rollout[-1].pipeline_state._impl.contact.geom)[0]
  assert set(pairs.ravel()) <= allowed
  names = {tuple(sorted(m.geom(int(g)).name for g in p)) for p in pairs}
  assert ("pad1", "pad2") not in names and ("object", "table") in names
  # The pad contacts the env found when it was built (from collision's list alone) are those of a stepped state.
  for pad, ids in zip(("pad1", "pad2"), env._pad_contacts):
    want = sorted((m.geom(pad).id, m.geom("object").id))
    assert list(ids) == [i for i, p in enumerate(pairs) if sorted(p) == want] and len(ids) > 0
  arm = [i for i in range(m.ngeom) if i not in allowed]
  assert np.all(m.geom_contype[arm] == 0) and np.all(m.geom_conaffinity[arm] == 0)


def test_scripted_grasp_and_lift(env, batch_reset, batch_step):
  policy = jax.jit(jax.vmap(lambda s: scripted_action(env, s)))
  state = batch_reset(jax.random.PRNGKey(7))
  grasped_at, heights, widths = [], [], []
  for _ in range(200):  # 4 s: approach, descend, close, lift, hold
    state = batch_step(state, policy(state))
    grasped_at.append(np.asarray(state.metrics["grasped"]))
    heights.append(np.asarray(state.metrics["object_height"]))
    widths.append(np.asarray(state.metrics["finger_dist"]))
  assert np.all(np.asarray(state.metrics["success"]) == 1.0), "every env must end grasped and lifted"
  assert np.min(heights[-1]) >= env.config.lift_height
  assert np.all(np.stack(grasped_at)[:60] == 0)  # not grasped while still approaching
  # A held box sits between the pads: evaluate's enclosed_rate counts it (2.5 cm for the 4 cm box, shut at 1 cm).
  # (Not on the first step of contact: the closing pads first sink about 1 cm into each face.)
  assert env.enclosed_width == pytest.approx(0.025, abs=1e-4)
  assert np.all(widths[-1] >= env.enclosed_width)
  assert np.all(((np.stack(grasped_at) > 0) & (np.stack(widths) >= env.enclosed_width)).any(0))


def test_nan_physics_ends_episode_only(env, batch_reset, batch_step):
  state = batch_reset(jax.random.PRNGKey(3))
  action = jnp.zeros((BATCH, env.action_size)).at[0].set(jnp.nan)  # poisons env 0's physics
  nxt = batch_step(state, action)
  assert np.asarray(nxt.done).tolist() == [1.0] + [0.0] * (BATCH - 1)
  assert float(nxt.metrics["physics_nan"][0]) == 1.0 and float(nxt.metrics["physics_nan"][1:].sum()) == 0.0
  for leaf in (nxt.obs, nxt.reward, *nxt.info["subtask_rewards"].values(), nxt.pipeline_state.qpos):
    assert np.all(np.isfinite(leaf))
  np.testing.assert_allclose(nxt.pipeline_state.qpos[0], state.pipeline_state.qpos[0])


def home_starts(starts, n: int):
  """n home starts (hand at home, claw open, object at rest) of the `starts` fixture's batch: the cartesian tests
  start from these, so that no other reset program is compiled for them."""
  cfg, _, _, state = starts
  held = np.asarray(state.metrics["grasped"]) == 1.0
  near = ~held & (np.asarray(state.metrics["hand_object_dist"]) < cfg.near_height + 2 * cfg.near_noise)
  home = np.flatnonzero(~held & ~near)[:n]
  assert len(home) == n
  return jax.tree.map(lambda x: x[home], state)


def test_cartesian_actions_move_the_hand_and_grasp(starts):
  """action_mode=cartesian: actions move the hand target by hand_step, the hand follows by IK, and a
  cartesian scripted grasp lifts the box; r_gripper carries the grip_grasp / grip_lift terms."""
  env = GraspEnv(action_mode="cartesian", hand_step=0.01, grip_grasp=1.5, grip_lift=3.0)
  assert env.action_size == 4 and env.observation_size == 27
  n = 4
  step = jax.jit(jax.vmap(env.step))
  state = home_starts(starts, n)
  hand_id, obj_id = env.mj_model.site("hand").id, env.mj_model.site("object").id
  start = np.asarray(state.info["hand_target"])
  np.testing.assert_allclose(start, state.pipeline_state.site_xpos[:, hand_id], atol=1e-6)
  for _ in range(10):
    state = step(state, jnp.tile(jnp.array([1.0, -0.5, 0.0, 1.0]), (n, 1)))
  np.testing.assert_allclose(np.asarray(state.info["hand_target"]) - start, np.tile([0.1, -0.05, 0.0], (n, 1)), atol=1e-5)
  hand = np.asarray(state.pipeline_state.site_xpos[:, hand_id])
  assert np.all(np.linalg.norm(hand - np.asarray(state.info["hand_target"]), axis=-1) < 0.03)
  np.testing.assert_allclose(state.obs[:, -3:], np.asarray(state.info["hand_target"]) - hand, atol=1e-5)
  obj = np.asarray(state.pipeline_state.site_xpos[:, obj_id])


  state = move_hand(env, step, state, obj + [0, 0, 0.08], 1.0, 40)
  state = move_hand(env, step, state, obj, 1.0, 20)
  state = move_hand(env, step, state, obj, -1.0, 20)
  state = move_hand(env, step, state, obj + [0, 0, 0.12], -1.0, 30)
  m = state.metrics
  assert np.all(np.asarray(m["success"]) == 1.0), "the cartesian scripted grasp must lift every box"
  xpos = state.pipeline_state.site_xpos
  hand, obj, ft1, ft2 = (xpos[:, env.mj_model.site(s).id] for s in ("hand", "object", "fingertip1", "fingertip2"))
  cfg = env.config
  expected = (rewards.gripper_reward(hand, obj, ft1, ft2, cfg.c1, cfg.c2, cfg.c3, cfg.reach_eps)
              + 1.5 * m["reward_grasp"] + 3.0 * m["reward_lift"])
  np.testing.assert_allclose(state.info["subtask_rewards"]["gripper"], expected, rtol=1e-5, atol=1e-6)
  assert float(m["reward_lift"].min()) == 1.0


def env_names(state) -> list[str]:
  names = sorted(state.info["subtask_rewards"])
  assert names == ["gripper", "reacher"]
  return names


def test_move_and_wall_costs_charge_every_reward(starts):
  """move_cost: r_reacher, r_gripper and the task reward each lose move_cost * |xyz move|^2, the move
  clipped to [-1, 1] as the env carries it out; the claw command is free; the physics is unchanged.
  wall_cost charges only what the workspace clips off the move. (One env carries both costs: one
  compile fewer; the wall's share is zero where nothing is clipped.)"""
  kw = dict(action_mode="cartesian", hand_step=0.01, grip_grasp=1.5, grip_lift=3.0)  # the cartesian test's step
  free, costly = GraspEnv(**kw), GraspEnv(**kw, move_cost=0.1, wall_cost=0.5)
  free_step, costly_step = jax.jit(jax.vmap(free.step)), jax.jit(jax.vmap(costly.step))
  state = home_starts(starts, 4)
  action = jnp.array([[0.5, 0.0, -3.0, 1.0], [0.0, 0.0, 0.0, -1.0], [1.0, 1.0, 1.0, 0.0], [-0.2, 0.1, 0.0, 1.0]])
  a, b = free_step(state, action), costly_step(state, action)
  assert np.all(np.asarray(a.info["hand_target"][:, 2]) > WORKSPACE_LO[2] + 0.02)  # no move here reaches a wall
  cost = 0.1 * np.sum(np.clip(np.asarray(action[:, :3]), -1, 1) ** 2, axis=1)
  np.testing.assert_allclose(np.asarray(a.reward) - np.asarray(b.reward), cost, rtol=1e-5, atol=1e-6)
  for name in env_names(a):
    np.testing.assert_allclose(np.asarray(a.info["subtask_rewards"][name] - b.info["subtask_rewards"][name]), cost,
                               rtol=1e-5, atol=1e-6)
  np.testing.assert_array_equal(a.pipeline_state.qpos, b.pipeline_state.qpos)
  with pytest.raises(ValueError, match="env.move_cost=0.1 is invalid: must be >= 0, and 0 unless action_mode=cartesian"):
    GraspConfig(move_cost=0.1)
  # wall_cost: only the part of the move that the workspace clips away, in hand steps. Env 0's target
  # sits 2 mm above the workspace floor: of its 1 cm move down (-3, clipped to -1), 8 mm are clipped.
  target = state.info["hand_target"].at[0, 2].set(WORKSPACE_LO[2] + 0.002)
  low = state.replace(info=state.info | {"hand_target": target})
  a, c = free_step(low, action), costly_step(low, action)
  wall = np.array([0.5 * 0.8 ** 2, 0, 0, 0])
  np.testing.assert_allclose(np.asarray(a.reward - c.reward), cost + wall, atol=1e-5)
  for name in env_names(a):
    np.testing.assert_allclose(np.asarray(a.info["subtask_rewards"][name] - c.info["subtask_rewards"][name]),
                               cost + wall, atol=1e-5)


@pytest.fixture(scope="module")
def starts():
  """The three kinds of start in one batch: near_start=0.3 and held_start=0.4 beside home starts kept at least
  min_start_dist=0.2 from the object (more than the default's closest: test_reset_region_and_min_distance), with
  the cartesian test's step (one env, one reset compiled for the cartesian, cost, near, held, distance and
  contact-flag tests)."""
  cfg = GraspConfig(action_mode="cartesian", hand_step=0.01, grip_grasp=1.5, grip_lift=3.0,
                    near_start=0.3, held_start=0.4, held_height=0.06, min_start_dist=0.2)
  env = GraspEnv(cfg)
  keys = jax.random.split(jax.random.PRNGKey(4), 128)
  return cfg, env, keys, jax.jit(jax.vmap(env.reset))(keys)


def test_near_start_puts_the_open_claw_above_the_object(starts):
  """near_start, a start-state curriculum: that share of the episodes starts with the hand near_height above
  the object's centre up to near_noise per coordinate (the gripper skill's pre-training starts, at
  near_start=1), the claw open and the object at rest in its region; home starts as in the paper."""
  cfg, env, _, state = starts
  xpos = np.asarray(state.pipeline_state.site_xpos)
  hand, obj = xpos[:, env.mj_model.site("hand").id], xpos[:, env.mj_model.site("object").id]
  d = np.linalg.norm(hand - obj, axis=-1)
  held = np.asarray(state.metrics["grasped"]) == 1.0
  near = ~held & (d < cfg.near_height + 2 * cfg.near_noise)
  assert 0.2 < near.mean() < 0.4 and np.all(d[~near & ~held] >= cfg.min_start_dist - 1e-6)
  offset = (hand - obj)[near]
  assert np.all(np.abs(offset[:, :2]) <= cfg.near_noise + 2e-3)
  assert np.all(np.abs(offset[:, 2] - cfg.near_height) <= cfg.near_noise + 2e-3)
  assert offset[:, :2].std(0).min() > 0.005, "the start must vary around the object"
  assert np.all((obj[:, 0] >= cfg.object_x[0]) & (obj[:, 0] <= cfg.object_x[1]))
  assert np.all(np.abs(obj[~held, 2] - env._obj_rest_z) < 1e-6)
  np.testing.assert_allclose(state.metrics["finger_dist"][~held], env._open_width, atol=1e-4)


def test_held_start_puts_the_object_between_the_closed_pads(starts):
  """held_start=0.4 beside near_start=0.3, a reverse curriculum for the lift: 40 % of the episodes
  start with the object lifted 1 cm to held_height, the hand at its centre and both pads on it; held
  this way it stays up with the claw closed and falls when the claw opens. The three kinds of start
  are disjoint (one uniform draw decides)."""
  cfg, env, _, state = starts
  n = state.obs.shape[0]
  m = {k: np.asarray(v) for k, v in state.metrics.items()}
  held = m["grasped"] == 1.0
  near = ~held & (m["hand_object_dist"] < cfg.near_height + 2 * cfg.near_noise)
  home = ~held & ~near
  assert 0.3 < held.mean() < 0.5 and 0.2 < near.mean() < 0.4, (held.mean(), near.mean())
  assert np.all(m["hand_object_dist"][held] < 1e-4)
  assert np.all((m["object_height"][held] >= 0.01 - 1e-6) & (m["object_height"][held] <= 0.06 + 1e-6))
  assert m["object_height"][held].std() > 0.01, "held heights must spread over [1 cm, held_height]"
  assert np.all(m["finger_dist"][held] < env._open_width - 0.04)
  assert np.all(np.abs(m["object_height"][~held]) < 1e-6) and np.all(m["hand_object_dist"][home] >= cfg.min_start_dist - 1e-6)
  # The starts stepped 4 at a time: the program of the cartesian test's step (the start kinds and the distance
  # are reset's alone), so it is compiled once.
  step = jax.jit(jax.vmap(env.step))

  def hold(claw, steps=15, width=4):
    parts = []
    for i in range(0, n, width):
      s = jax.tree.map(lambda x: x[i:i + width], state)
      for _ in range(steps):
        s = step(s, jnp.tile(jnp.array([0.0, 0.0, 0.0, claw]), (width, 1)))
      parts.append(s.metrics)
    return {k: np.concatenate([np.asarray(p[k]) for p in parts])[held] for k in parts[0]}

  closed, opened = hold(-0.6), hold(1.0)
  high = m["object_height"][held] > 0.025  # the arm sags about 1 cm under the load before it settles
  assert np.all(closed["grasped"] == 1.0) and high.sum() > 10 and np.all(closed["object_height"][high] > 0.01)
  assert np.all(opened["grasped"] == 0.0) and np.all(opened["object_height"] < 0.002)


def test_obs_contact_appends_each_pads_contact_flag(starts):
  """env.obs_contact: two flags after the rest of the observation, 1 where a pad touches the object. A
  held start touches with both pads, a near or home start with neither; the rest of the observation is
  the one the env gives without the key (same starts)."""
  cfg, _, keys, plain = starts
  env = GraspEnv(dataclasses.replace(cfg, obs_contact=True))
  state = jax.jit(jax.vmap(env.reset))(keys)
  assert state.obs.shape == (len(keys), env.observation_size) and env.observation_size == plain.obs.shape[1] + 2
  held = np.asarray(state.metrics["grasped"]) == 1.0
  assert 0 < held.sum() < len(keys)
  np.testing.assert_array_equal(state.obs[:, :-2], plain.obs)
  np.testing.assert_array_equal(state.obs[:, -2:], np.repeat(held[:, None], 2, 1).astype(np.float32))


@pytest.mark.parametrize("key, value", [("c1", 0.5), ("c2", -1.0), ("c3", 0.0), ("episode_length", 0),
                                        ("sim_dt", 0.03), ("min_start_dist", 5.0), ("action_mode", "torque"),
                                        ("hand_step", 0.0), ("grip_lift", -1.0),
                                        ("near_start", 1.5), ("near_noise", -0.01), ("held_start", 1.5),
                                        ("held_height", 0.005), ("solver", "pgs"), ("solver", ["newton"]), ("solver_iterations", 0),
                                        ("solver_iterations", 10**10),
                                        ("ls_iterations", 2.5), ("finger_damping", -1.0),
                                        ("physics_precision", "tf32"), ("obs_contact", "yes")])
def test_config_refuses_bad_values(key, value):
  with pytest.raises(ValueError, match=f"env.{key}"):
    dataclasses.replace(GraspConfig(), **{key: value})


def test_near_and_held_starts_must_share_one_episode_budget():
  with pytest.raises(ValueError, match=r"env.held_start=0.5 is invalid: must be in \[0, 1 - near_start\] = \[0, 0.4\]"):
    GraspConfig(near_start=0.6, held_start=0.5)


def test_solver_keys_reach_the_mjx_model():
  """env.solver / solver_iterations / ls_iterations replace the scene file's <option> (defaults: its values)."""
  import mujoco

  default, fast = GraspEnv().mjx_model.opt, GraspEnv(solver="cg", solver_iterations=2, ls_iterations=3).mjx_model.opt
  assert (default.solver, default.iterations, default.ls_iterations) == (mujoco.mjtSolver.mjSOL_NEWTON, 5, 8)
  assert (fast.solver, fast.iterations, fast.ls_iterations) == (mujoco.mjtSolver.mjSOL_CG, 2, 3)


def test_finger_damping_reaches_both_claw_joints_only():
  """env.finger_damping sets both slide joints' damping (default: the scene file's 1) and nothing else."""
  fingers = [NUM_ARM_JOINTS, NUM_ARM_JOINTS + 1]  # the slide joints' dofs follow the arm's
  default, damped = np.asarray(GraspEnv().mjx_model.dof_damping), np.asarray(GraspEnv(finger_damping=20.0).mjx_model.dof_damping)
  np.testing.assert_array_equal(default[fingers], [1.0, 1.0])
  np.testing.assert_array_equal(damped[fingers], [20.0, 20.0])
  np.testing.assert_array_equal(np.delete(damped, fingers), np.delete(default, fingers))


def test_physics_precision_reaches_every_dot_of_reset_and_step(env):
  """env.physics_precision=highest traces every matmul of reset and step (all of them MJX's physics) at full
  float32, what TF32 on a GPU would round; default leaves them at JAX's default (no precision of their own)."""
  key, action = jax.random.PRNGKey(0), jnp.zeros(env.action_size)

  def dots(e):
    state = jax.eval_shape(e.reset, key)
    jaxprs = [str(jax.make_jaxpr(e.reset)(key)), str(jax.make_jaxpr(e.step)(state, action))]
    return [j.count("Precision.HIGHEST, Precision.HIGHEST") for j in jaxprs], [j.count("dot_general[") for j in jaxprs]

  (plain_hi, plain_n), (full_hi, full_n) = dots(env), dots(GraspEnv(physics_precision="highest"))
  assert plain_hi == [0, 0] and min(plain_n) > 50
  assert full_n == plain_n and full_hi == full_n
