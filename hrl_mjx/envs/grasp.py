"""GraspEnv: the paper's reach-and-grip task on the arm-claw scene, stepped by MJX, brax Env API."""

from __future__ import annotations

import contextlib
import dataclasses
import os
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from brax.envs.base import Env, State
from mujoco import mjx

from hrl_mjx import rewards
from hrl_mjx.config import is_int

ASSET = os.path.join(os.path.dirname(__file__), "assets", "arm_claw.xml")

# Arm geometry of arm_claw.xml, used by the analytic inverse kinematics below.
SHOULDER_HEIGHT = 0.15
UPPER_ARM = 0.25
FOREARM = 0.25
WRIST_TO_HAND = 0.098
NUM_ARM_JOINTS = 4
FINGER_OPEN = 0.04
ACTION_MODES = ("joint", "cartesian")
REACH_SHAPES = ("linear", "tanh")
SOLVERS = {"newton": mujoco.mjtSolver.mjSOL_NEWTON, "cg": mujoco.mjtSolver.mjSOL_CG}
PRECISIONS = ("default", "high", "highest")  # jax's matmul precisions for the physics (GraspConfig.physics_precision)
# Box the cartesian hand target is kept in (metres, arm base frame): above the table, within reach.
WORKSPACE_LO = (0.08, -0.35, 0.005)
WORKSPACE_HI = (0.50, 0.35, 0.30)
HELD_MIN_HEIGHT = 0.01  # a held start lifts the object at least this much: the pads then clear the table


@dataclasses.dataclass(frozen=True)
class GraspConfig:
  """Task settings; `GraspEnv(**overrides)` replaces any of them."""

  episode_length: int = 500  # control steps per episode (paper: 500)
  ctrl_dt: float = 0.02  # seconds per control step (policy rate 50 Hz)
  sim_dt: float = 0.005  # MuJoCo timestep; ctrl_dt / sim_dt substeps per control step
  # The constraint solver (these replace arm_claw.xml's <option>): speed levers, benchmarks/levers.py.
  solver: str = "newton"  # newton | cg
  solver_iterations: int = 5  # at most this many solver iterations per physics step
  ls_iterations: int = 8  # at most this many line-search iterations per solver iteration
  # Damping of the claw's two slide joints, N s/m (arm_claw.xml: 1). The pad-object contact's time
  # constant is already at MuJoCo's floor of 2 timesteps, so the closing speed sets how far a pad sinks
  # into the object on first contact: about 1 cm per face at 1, 0.4 cm at 20 (benchmarks/pad_contact.py).
  finger_damping: float = 1.0
  # The matmul precision of the physics (MJX's dots: mass matrix, constraint Jacobians, the solver).
  # default: JAX's, which on an NVIDIA card since Ampere is TF32 (a 10-bit mantissa) for float32 | high |
  # highest: full float32, as on a CPU, which computes float32 dots in full whatever this says. The
  # networks keep JAX's default.
  physics_precision: str = "default"
  object_x: tuple[float, float] = (0.25, 0.42)  # object centre region, metres from the arm base
  object_y: tuple[float, float] = (-0.15, 0.15)
  object_yaw_noise: float = 0.0  # radians of random yaw on top of facing the arm base
  min_start_dist: float = 0.12  # minimum d(H, C) at reset (paper 5.1: "sufficient distance")
  home_hand: tuple[float, float, float] = (0.22, 0.0, 0.14)  # hand position of the home pose
  home_noise: float = 0.05  # uniform noise (radians) on each arm joint of the home pose
  # The share of episodes that start with the open claw above the object instead of at home: the hand
  # near_height above the object's centre, each coordinate moved by up to near_noise metres. 0: the
  # paper's starts (home pose, object at least min_start_dist away); 1: every episode (the gripper
  # skill's pre-training in Klimek et al.); in between: a start-state curriculum. Evaluation (hrl_mjx.
  # evaluate, render) starts every episode at home unless told otherwise.
  near_start: float = 0.0
  near_height: float = 0.06
  near_noise: float = 0.02
  # The share of episodes (drawn apart from near_start's, which it must leave room for) that start
  # with the object already held: both pads pressed 1 mm into its faces, the hand at its centre, the
  # object lifted uniformly between 1 cm (the pads clear the table) and held_height above its rest.
  # A reverse curriculum for the lift: the worker meets the states where holding and going up pay
  # before it can reach them on its own. 0: the paper's starts.
  held_start: float = 0.0
  held_height: float = 0.05
  # Eq. 16: r_gripper = c1 d(H,C) + c2 1[d(H,C) < eps] + c3 d(FT1,FT2); the paper fixes only the
  # signs c1, c3 < 0 < c2.
  c1: float = -1.0
  c2: float = 1.0
  c3: float = -2.0
  reach_eps: float = 0.02  # eps of eq. 16 and of the `reached` metric, metres
  lift_height: float = 0.05  # `lifted`: object this far above its rest height while grasped
  # The env's own task reward (what a flat baseline and, by default, the manager optimise):
  # w_reach (1 - tanh(reach_scale d(H,C))) + w_grasp grasped + w_lift grasped min(lift/lift_height, 1)
  w_reach: float = 1.0
  w_grasp: float = 1.0
  w_lift: float = 2.0
  reach_scale: float = 10.0
  # Beyond the paper (defaults keep eq. 16 as written): terms added to r_gripper, so that a worker
  # trained on eq. 17 is paid for holding and lifting the object, not only for closing the claw.
  grip_grasp: float = 0.0  # + grip_grasp * grasped
  grip_lift: float = 0.0  # + grip_lift * grasped * min(lift / lift_height, 1)
  # linear: d(H, C) enters eq. 15 and 16 as written | tanh: as tanh(reach_scale d) - 1, steep near the object
  reach_shape: str = "linear"
  grip_close_radius: float = 0.0  # > 0: eq. 16 claw term = c3 (d(FT1, FT2) - open width) within this d(H, C), 0 farther
  # Actions. joint (the paper's arm): 4 absolute joint-position targets + claw. cartesian: a move of
  # the hand target by up to hand_step metres per control step along x, y, z (the joints follow by
  # analytic inverse kinematics, claw kept pointing down) + claw.
  action_mode: str = "joint"
  hand_step: float = 0.01
  # cartesian only: r_reacher, r_gripper and the task reward each pay move_cost * |move|^2 per step
  # (move: the x, y, z action). A push into the table, which the workspace clips to nothing, then
  # costs something, so the worker's mean move there returns towards 0 and its noise explores upwards.
  move_cost: float = 0.0
  # cartesian only: the same, but only for the part of the move that the workspace clips away (in
  # units of hand_step): moving freely costs nothing, so the worker's exploration noise is not taxed.
  wall_cost: float = 0.0
  # Beyond the paper: the observation also holds each pad's contact with the object (two 0/1 flags, as a
  # gripper's touch sensors give). It did not help the two runs that grip and never lift
  # (benchmarks/RESULTS.md, session 25).
  obs_contact: bool = False

  def __post_init__(self):
    checks = [
        ("episode_length", self.episode_length > 0, "an integer > 0"),
        ("ctrl_dt", self.ctrl_dt > 0, "> 0"),
        ("sim_dt", 0 < self.sim_dt <= self.ctrl_dt, f"in (0, ctrl_dt={self.ctrl_dt}]"),
        ("c1", self.c1 < 0, "< 0 (paper: c1 < 0)"),
        ("c2", self.c2 > 0, "> 0 (paper: c2 > 0)"),
        ("c3", self.c3 < 0, "< 0 (paper: c3 < 0)"),
        ("reach_eps", self.reach_eps > 0, "> 0"),
        ("lift_height", self.lift_height > 0, "> 0"),
        ("min_start_dist", self.min_start_dist >= 0, ">= 0"),
        ("grip_grasp", self.grip_grasp >= 0, ">= 0"),
        ("grip_lift", self.grip_lift >= 0, ">= 0"),
        ("near_start", 0.0 <= self.near_start <= 1.0, "in [0, 1] (the share of episodes starting near the object)"),
        ("near_height", self.near_height >= 0, ">= 0 (metres above the object's centre)"),
        ("near_noise", self.near_noise >= 0, ">= 0 (metres)"),
        ("held_start", 0.0 <= self.held_start <= 1.0 - self.near_start,
         f"in [0, 1 - near_start] = [0, {1.0 - self.near_start:g}] (the share of episodes starting held)"),
        ("held_height", self.held_height >= HELD_MIN_HEIGHT, f">= {HELD_MIN_HEIGHT} (metres above rest)"),
        ("solver", isinstance(self.solver, str) and self.solver in SOLVERS, f"one of {', '.join(SOLVERS)}"),
        ("solver_iterations", is_int(self.solver_iterations) and 0 < self.solver_iterations <= 1000, "an integer in [1, 1000]"),
        ("ls_iterations", is_int(self.ls_iterations) and 0 < self.ls_iterations <= 1000, "an integer in [1, 1000]"),
        ("finger_damping", self.finger_damping >= 0, ">= 0 (N s/m)"),
        ("physics_precision", self.physics_precision in PRECISIONS, f"one of {', '.join(PRECISIONS)}"),
        ("action_mode", self.action_mode in ACTION_MODES, f"one of {', '.join(ACTION_MODES)}"),
        ("hand_step", self.hand_step > 0, "> 0 (metres per control step)"),
        ("move_cost", self.move_cost >= 0 and (self.move_cost == 0 or self.action_mode == "cartesian"),
         ">= 0, and 0 unless action_mode=cartesian"),
        ("wall_cost", self.wall_cost >= 0 and (self.wall_cost == 0 or self.action_mode == "cartesian"),
         ">= 0, and 0 unless action_mode=cartesian"),
        ("reach_shape", self.reach_shape in REACH_SHAPES, f"one of {', '.join(REACH_SHAPES)}"),
        ("grip_close_radius", self.grip_close_radius >= 0, ">= 0 (0: eq. 16 as written)"),
        ("obs_contact", isinstance(self.obs_contact, bool), "true or false"),
        ("object_x", self.object_x[0] <= self.object_x[1], "a (low, high) pair with low <= high"),
        ("object_y", self.object_y[0] <= self.object_y[1], "a (low, high) pair with low <= high"),
    ]
    for key, ok, allowed in checks:
      if not ok:
        raise ValueError(f"env.{key}={getattr(self, key)!r} is invalid: must be {allowed}")
    steps = self.ctrl_dt / self.sim_dt
    if abs(steps - round(steps)) > 1e-6:
      raise ValueError(f"env.ctrl_dt={self.ctrl_dt} must be a multiple of env.sim_dt={self.sim_dt}")
    corners = np.array([[x, y] for x in self.object_x for y in self.object_y])
    far = np.max(np.linalg.norm(corners - np.array(self.home_hand[:2]), axis=-1))
    if np.hypot(far, self.home_hand[2] - 0.02) < self.min_start_dist + 0.03:
      raise ValueError(
          f"env.min_start_dist={self.min_start_dist} cannot be met inside object_x/object_y "
          "from home_hand: lower it or widen the region")

  @property
  def n_substeps(self) -> int:
    return int(round(self.ctrl_dt / self.sim_dt))


def default_config() -> GraspConfig:
  """The defaults of GraspEnv (episode of 500 control steps, as in the paper)."""
  return GraspConfig()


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
  `state.info["subtask_rewards"]` holds (r_reacher, r_gripper) of the step, `state.reward` the task
  reward of GraspConfig.
  """

  def __init__(self, config: GraspConfig | None = None, **overrides: Any):
    config = config or default_config()
    self.config = dataclasses.replace(config, **overrides) if overrides else config
    spec = mujoco.MjSpec.from_file(ASSET)
    spec.option.timestep = self.config.sim_dt
    spec.option.solver = SOLVERS[self.config.solver]
    spec.option.iterations = self.config.solver_iterations
    spec.option.ls_iterations = self.config.ls_iterations
    for finger in ("finger1", "finger2"):
      spec.joint(finger).damping[0] = self.config.finger_damping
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
    data = self._placed(data.replace(qpos=qpos, ctrl=robot_q))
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
      subtask, reward = subtask - cost, reward - cost
    nan = (~finite).astype(jnp.float32)
    info["subtask_rewards"] = subtask * finite
    metrics = state.metrics | metrics | {"physics_nan": nan}  # keep keys that wrappers added
    return state.replace(pipeline_state=data, obs=obs, reward=reward * finite,
                         done=jnp.maximum(state.done, nan), metrics=metrics, info=info)

  # --- helpers ------------------------------------------------------------------------------

  def _placed(self, data: mjx.Data) -> mjx.Data:
    """Positions and contacts of a state at rest: what the observation and metrics read.

    Not a full mjx.forward: the dynamics fields (qacc, constraint forces) stay as make_data left
    them. mjx.step recomputes them all from qpos, qvel and ctrl before it integrates, so the
    trajectory is the same bit for bit, and the training iteration, whose reset held two full
    mjx.forward calls, compiles about 15 % faster (benchmarks/PERF_NOTES.md).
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
    """Observation, metrics, (r_reacher, r_gripper) and task reward of a state."""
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
    return obs, metrics, jnp.stack([r_reacher, r_gripper]), reward
