"""GraspEnv: the paper's reach-and-grip task on the arm-claw scene, stepped by MJX, brax Env API."""

from __future__ import annotations

import contextlib
import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from brax.envs.base import Env, State
from mujoco import mjx  # its "Failed to import warp" lines: see hrl_mjx/__init__.py

from hrl_mjx import rewards
from hrl_mjx.tasks.grasp import SCENE
from hrl_mjx.tasks.grasp.config import HELD_MIN_HEIGHT, GraspConfig, default_config

# Arm geometry of arm_claw.xml, used by the analytic inverse kinematics below.
SHOULDER_HEIGHT = 0.15
UPPER_ARM = 0.25
FOREARM = 0.25
WRIST_TO_HAND = 0.098
NUM_ARM_JOINTS = 4
FINGER_OPEN = 0.04
SOLVERS = {"newton": mujoco.mjtSolver.mjSOL_NEWTON, "cg": mujoco.mjtSolver.mjSOL_CG}  # GraspConfig.solver
# Box the cartesian hand target is kept in (metres, arm base frame): above the table, within reach.
WORKSPACE_LO = (0.08, -0.35, 0.005)
WORKSPACE_HI = (0.50, 0.35, 0.30)


def arm_ik(hand_pos: jnp.ndarray) -> jnp.ndarray:
  """Joint angles [..., 4] that put the hand site at `hand_pos` [..., 3] with the claw pointing down.

  Elbow-up solution; targets out of reach are pulled onto the workspace boundary.
  """
  x, y, z = hand_pos[..., 0], hand_pos[..., 1], hand_pos[..., 2]
  yaw = jnp.arctan2(y, x)
  u = jnp.hypot(x, y)
  v = SHOULDER_HEIGHT - (z + WRIST_TO_HAND)  # downward from the shoulder, in the arm plane
  d2 = u**2 + v**2
  cos_elbow = (d2 - UPPER_ARM**2 - FOREARM**2) / (2 * UPPER_ARM * FOREARM)
  elbow = jnp.arccos(jnp.clip(cos_elbow, -1.0, 1.0))
  shoulder = jnp.arctan2(v, u) - jnp.arctan2(FOREARM * jnp.sin(elbow), UPPER_ARM + FOREARM * jnp.cos(elbow))
  wrist = -(shoulder + elbow)
  return jnp.stack([yaw, shoulder, elbow, wrist], axis=-1)


def _yaw_quat(yaw: jnp.ndarray) -> jnp.ndarray:
  return jnp.array([jnp.cos(yaw / 2), 0.0, 0.0, jnp.sin(yaw / 2)])


_contact_geoms = jax.jit(lambda m, d: mjx.collision(m, d)._impl.contact.geom)  # see GraspEnv.__init__


class GraspEnv(Env):
  """Reach-and-grip with the arm-claw scene (paper 5.1), following brax's Env API.

  Actions are numbers in [-1, 1]. With action_mode=joint (default), 5: position targets for the 4 arm
  joints over their ranges and one claw command (-1 closed, +1 open) driving both fingers. With
  action_mode=cartesian, 4: a move of the hand target (x, y, z, in units of hand_step) and the claw
  command; the target lives in `state.info["hand_target"]` and is observed too.
  `state.info["subtask_rewards"]` holds the step's sub-task rewards by name (`subtask_names`: r_reacher of
  eq. 15, r_gripper of eq. 16), `state.reward` the task reward of GraspConfig.
  """

  subtask_names = ("reacher", "gripper")  # alpha weighs the first (eq. 17)

  def __init__(self, config: GraspConfig | None = None, **overrides: Any):
    config = config or default_config()
    self.config = dataclasses.replace(config, **overrides) if overrides else config
    spec = mujoco.MjSpec.from_file(SCENE)
    spec.option.timestep = self.config.sim_dt
    spec.option.solver = SOLVERS[self.config.solver]
    spec.option.iterations = self.config.solver_iterations
    spec.option.ls_iterations = self.config.ls_iterations
    for finger in ("finger1", "finger2"):
      spec.joint(finger).damping[0] = self.config.finger_damping
    self._edit_scene(spec)
    self.mj_model = spec.compile()
    self.mjx_model = mjx.put_model(self.mj_model)
    m = self.mj_model
    self._hand = m.site("hand").id
    self._ft1 = m.site("fingertip1").id
    self._ft2 = m.site("fingertip2").id
    self._obj_site = m.site("object").id
    self._obj_qadr = m.jnt_qposadr[m.joint("object").id]
    self._obj_vadr = m.jnt_dofadr[m.joint("object").id]
    self._obj_rest_z = float(m.geom("object").size[2])
    self._nq_robot = NUM_ARM_JOINTS + 2
    self._ctrl_lo = jnp.asarray(m.actuator_ctrlrange[:, 0])
    self._ctrl_hi = jnp.asarray(m.actuator_ctrlrange[:, 1])
    self._home = jnp.concatenate([arm_ik(jnp.asarray(self.config.home_hand)), jnp.full(2, FINGER_OPEN)])
    # MJX keeps a fixed list of candidate contacts; find those between each pad and the object. The list
    # is fixed when mjx.collision is traced: a program returning only it keeps none of the collision maths
    # and compiles in a second, where a whole mjx.forward took half a minute on CPU for each new model.
    geoms = np.asarray(_contact_geoms(self.mjx_model, mjx.make_data(self.mjx_model)))
    obj, pads = m.geom("object").id, (m.geom("pad1").id, m.geom("pad2").id)
    self._pad_contacts = [np.flatnonzero(np.all(np.sort(geoms, axis=1) == sorted((p, obj)), axis=1)) for p in pads]
    if any(len(ids) == 0 for ids in self._pad_contacts):
      raise ValueError("arm_claw.xml: pads and object must be able to collide")
    claw = mujoco.MjData(m)

    def claw_width(finger: float) -> float:  # fingertip distance with both fingers at `finger`
      claw.qpos[NUM_ARM_JOINTS : self._nq_robot] = finger
      mujoco.mj_kinematics(m, claw)
      return float(np.linalg.norm(claw.site_xpos[self._ft1] - claw.site_xpos[self._ft2]))

    self._open_width = claw_width(FINGER_OPEN)
    shut_width = claw_width(0.0)
    # Fingertips at least this far apart while both pads touch the object: the object is between the
    # pads (their inner faces are about its width apart), not under a shut claw (halfway from shut to that).
    self.enclosed_width = 0.5 * (shut_width + 2 * float(m.geom("object").size[:2].min()))
    # Held starts: the finger opening at which each pad's surface is 1 mm inside the object's face.
    pad = m.geom("pad1")
    self._held_finger = float(m.geom("object").size[1] - abs(pad.pos[1]) + pad.size[0] - 1e-3)
    # Jitted, so that the programs of a process that hold the env (init, the iteration, evaluation) trace each of
    # them once: JAX keeps the trace of a jitted function and, under vmap, its batched form. Tracing MJX's Python is
    # seconds apiece on CPU; with this a warm-cache TINY run starts in 29 s instead of 41 s, the programs as before.
    self.reset = jax.jit(self.reset)
    self.step = jax.jit(self.step)

  # --- brax Env API -------------------------------------------------------------------------

  @property
  def observation_size(self) -> int:
    return 2 * self._nq_robot + 3 * 3 + 3 + 3 * self._cartesian + 2 * self.config.obs_contact

  @property
  def action_size(self) -> int:
    return (3 if self._cartesian else NUM_ARM_JOINTS) + 1

  @property
  def _cartesian(self) -> bool:
    return self.config.action_mode == "cartesian"

  @property
  def backend(self) -> str:
    return "mjx"

  @property
  def episode_length(self) -> int:
    return self.config.episode_length

  def reset(self, rng: jax.Array) -> State:
    cfg = self.config
    rng, k_arm, k_obj, k_yaw = jax.random.split(rng, 4)
    k_near = jax.random.fold_in(k_yaw, 1)  # apart, so that home starts draw what they always drew
    # Which start: u < near_start near, the next held_start of [0, 1) held, the rest home.
    u = jax.random.uniform(k_near)
    data = mjx.make_data(self.mjx_model)
    fingers = self._home[NUM_ARM_JOINTS:]
    obj_z = jnp.asarray(self._obj_rest_z)
    if cfg.near_start < 1.0:  # home: the object is placed far enough from where the hand is
      arm = self._home[:NUM_ARM_JOINTS] + jax.random.uniform(
          k_arm, (NUM_ARM_JOINTS,), minval=-cfg.home_noise, maxval=cfg.home_noise)
      robot_q = jnp.concatenate([arm, fingers])
      with self._precision():
        home = mjx.kinematics(self.mjx_model, data.replace(qpos=data.qpos.at[: self._nq_robot].set(robot_q)))
      obj_xy = self._sample_object_xy(k_obj, home.site_xpos[self._hand])
    if cfg.near_start > 0.0 or cfg.held_start > 0.0:  # an object anywhere in its region
      region_xy = jax.random.uniform(k_obj, (2,), minval=jnp.array([cfg.object_x[0], cfg.object_y[0]]),
                                     maxval=jnp.array([cfg.object_x[1], cfg.object_y[1]]))
    if cfg.near_start > 0.0:  # the open claw above the object
      above = jnp.concatenate([region_xy, jnp.array([self._obj_rest_z + cfg.near_height])])
      near_q = jnp.concatenate(
          [arm_ik(above + jax.random.uniform(k_arm, (3,), minval=-cfg.near_noise, maxval=cfg.near_noise)), fingers])
      if cfg.near_start == 1.0:
        robot_q, obj_xy = near_q, region_xy
      else:
        near = u < cfg.near_start
        robot_q, obj_xy = jnp.where(near, near_q, robot_q), jnp.where(near, region_xy, obj_xy)
    if cfg.held_start > 0.0:  # the object lifted between the closed pads, the hand at its centre
      held = (u >= cfg.near_start) & (u < cfg.near_start + cfg.held_start)
      lift = jax.random.uniform(jax.random.fold_in(k_yaw, 2), minval=HELD_MIN_HEIGHT, maxval=cfg.held_height)
      centre = jnp.concatenate([region_xy, (self._obj_rest_z + lift)[None]])
      held_q = jnp.concatenate([arm_ik(centre), jnp.full(2, self._held_finger)])
      robot_q, obj_xy = jnp.where(held, held_q, robot_q), jnp.where(held, region_xy, obj_xy)
      obj_z = jnp.where(held, centre[2], obj_z)
    qpos = data.qpos.at[: self._nq_robot].set(robot_q)
    yaw = jnp.arctan2(obj_xy[1], obj_xy[0]) + cfg.object_yaw_noise * jax.random.uniform(k_yaw, minval=-1, maxval=1)
    obj_q = jnp.concatenate([obj_xy, obj_z[None], _yaw_quat(yaw)])
    qpos = qpos.at[self._obj_qadr : self._obj_qadr + 7].set(obj_q)
    data = self._start_extras(data.replace(qpos=qpos, ctrl=robot_q), jax.random.fold_in(k_yaw, 3), obj_q[:3])
    data = self._placed(data)
    info = {"rng": rng}
    if self._cartesian:
      info["hand_target"] = data.site_xpos[self._hand]
    obs, metrics, subtask, reward = self._evaluate(data, info)
    info["subtask_rewards"] = subtask
    zero = jnp.zeros(())
    return State(data, obs, reward, zero, metrics | {"physics_nan": zero}, info)

  def step(self, state: State, action: jax.Array) -> State:
    action = jnp.clip(action, -1.0, 1.0)
    info = dict(state.info)
    lo, hi = self._ctrl_lo, self._ctrl_hi
    if self._cartesian:  # move the hand target; the arm's joint targets follow by IK
      wanted = state.info["hand_target"] + self.config.hand_step * action[:3]
      target = jnp.clip(wanted, jnp.asarray(WORKSPACE_LO), jnp.asarray(WORKSPACE_HI))
      info["hand_target"] = target
      arm = arm_ik(target)
    else:
      arm = lo[:NUM_ARM_JOINTS] + (action[:NUM_ARM_JOINTS] + 1.0) * 0.5 * (hi - lo)[:NUM_ARM_JOINTS]
    claw = lo[NUM_ARM_JOINTS:] + (action[-1] + 1.0) * 0.5 * (hi - lo)[NUM_ARM_JOINTS:]  # one command, both fingers
    ctrl = jnp.clip(jnp.concatenate([arm, claw]), lo, hi)
    data0 = state.pipeline_state.replace(ctrl=ctrl)
    with self._precision():
      data = jax.lax.fori_loop(0, self.config.n_substeps, lambda _, d: mjx.step(self.mjx_model, d), data0)
    # Physics that blows up ends this episode only: keep the last finite state, flag it.
    finite = jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel))
    data = jax.tree.map(lambda new, old: jnp.where(finite, new, old), data, data0)
    obs, metrics, subtask, reward = self._evaluate(data, info)
    if self.config.move_cost > 0 or self.config.wall_cost > 0:
      cost = (self.config.move_cost * jnp.sum(jnp.square(action[:3]))  # the move clipped to [-1, 1]
              + self.config.wall_cost * jnp.sum(jnp.square((wanted - target) / self.config.hand_step)))
      subtask, reward = {k: r - cost for k, r in subtask.items()}, reward - cost
    nan = (~finite).astype(jnp.float32)
    info["subtask_rewards"] = {k: r * finite for k, r in subtask.items()}
    metrics = state.metrics | metrics | {"physics_nan": nan}  # keep keys that wrappers added
    return state.replace(pipeline_state=data, obs=obs, reward=reward * finite,
                         done=jnp.maximum(state.done, nan), metrics=metrics, info=info)

  # --- what a task built on this scene changes --------------------------------------------------

  def _edit_scene(self, spec: mujoco.MjSpec) -> None:
    """Change the scene before it compiles (a subclass adds bodies or sites). The grasp task: nothing."""

  def _start_extras(self, data: mjx.Data, rng: jax.Array, obj_pos: jax.Array) -> mjx.Data:
    """Set what else an episode starts with (a subclass draws a goal), given where the object starts."""
    return data

  # --- helpers ------------------------------------------------------------------------------

  def _placed(self, data: mjx.Data) -> mjx.Data:
    """Positions and contacts of a state at rest: what the observation and metrics read.

    Not a full mjx.forward: the dynamics fields (qacc, constraint forces) stay as make_data left
    them. mjx.step recomputes them all from qpos, qvel and ctrl before it integrates, so the
    trajectory is the same bit for bit, and the training iteration, whose reset held two full
    mjx.forward calls, compiles about 15 % faster (docs/performance.md).
    """
    with self._precision():
      return mjx.collision(self.mjx_model, mjx.kinematics(self.mjx_model, data))

  def _precision(self):
    """The context the physics is traced in: config.physics_precision for its matmuls."""
    p = self.config.physics_precision
    return contextlib.nullcontext() if p == "default" else jax.default_matmul_precision(p)

  def _sample_object_xy(self, rng: jax.Array, hand: jax.Array, tries: int = 16) -> jax.Array:
    """First of `tries` uniform draws in the region that is min_start_dist from the hand.

    If none is, the region corner farthest from the hand (GraspConfig checks it is far enough).
    """
    cfg = self.config
    lo = jnp.array([cfg.object_x[0], cfg.object_y[0]])
    hi = jnp.array([cfg.object_x[1], cfg.object_y[1]])
    xy = jax.random.uniform(rng, (tries, 2), minval=lo, maxval=hi)
    corners = jnp.array([[x, y] for x in cfg.object_x for y in cfg.object_y])
    xy = jnp.concatenate([xy, corners])

    def dist(p):
      return rewards.distance(jnp.concatenate([p, jnp.full(p.shape[:-1] + (1,), self._obj_rest_z)], -1), hand)

    d = dist(xy)
    ok = d[:tries] >= cfg.min_start_dist
    fallback = tries + jnp.argmax(d[tries:])
    return xy[jnp.where(jnp.any(ok), jnp.argmax(ok), fallback)]

  def _evaluate(self, data: mjx.Data, info: dict):
    """Observation, metrics, sub-task rewards by name and task reward of a state."""
    cfg = self.config
    hand = data.site_xpos[self._hand]
    obj = data.site_xpos[self._obj_site]
    ft1, ft2 = data.site_xpos[self._ft1], data.site_xpos[self._ft2]
    d = rewards.distance(hand, obj)
    finger_dist = rewards.distance(ft1, ft2)
    height = obj[2] - self._obj_rest_z
    dist = data._impl.contact.dist  # MJX's static contact list (no public accessor yet)
    touching = [jnp.any(dist[ids] < 1e-3) for ids in self._pad_contacts]
    grasped = (touching[0] & touching[1]).astype(jnp.float32)
    lifted = grasped * (height >= cfg.lift_height)
    scale = cfg.reach_scale if cfg.reach_shape == "tanh" else None
    r_reacher = rewards.reacher_reward(hand, obj, scale)
    terms = {
        "reach": 1.0 - jnp.tanh(cfg.reach_scale * d),
        "grasp": grasped,
        "lift": grasped * jnp.clip(height / cfg.lift_height, 0.0, 1.0),
    }
    r_gripper = (rewards.gripper_reward(hand, obj, ft1, ft2, cfg.c1, cfg.c2, cfg.c3, cfg.reach_eps, scale,
                                        cfg.grip_close_radius or None, self._open_width)
                 + cfg.grip_grasp * terms["grasp"] + cfg.grip_lift * terms["lift"])
    reward = cfg.w_reach * terms["reach"] + cfg.w_grasp * terms["grasp"] + cfg.w_lift * terms["lift"]
    progress = data.time / (cfg.episode_length * cfg.ctrl_dt)
    obs = jnp.concatenate([
        data.qpos[: self._nq_robot], data.qvel[: self._nq_robot], hand, obj, obj - hand,
        finger_dist[None], height[None], progress[None]]
        + ([info["hand_target"] - hand] if self._cartesian else [])
        + ([jnp.stack(touching).astype(jnp.float32)] if cfg.obs_contact else []))
    metrics = {
        "hand_object_dist": d,
        "finger_dist": finger_dist,
        "object_height": height,
        "reached": (d < cfg.reach_eps).astype(jnp.float32),
        "grasped": grasped,
        "lifted": lifted,
        "success": lifted,
        **{f"reward_{k}": v for k, v in terms.items()},
        "r_reacher": r_reacher,
        "r_gripper": r_gripper,
    }
    return obs, metrics, {"reacher": r_reacher, "gripper": r_gripper}, reward
