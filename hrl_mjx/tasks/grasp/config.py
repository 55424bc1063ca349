"""GraspConfig: the grasp task's settings, their defaults and their checks (no JAX, no MuJoCo).

The one source of these defaults: the CLI's `env.*` keys are this dataclass's fields.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from hrl_mjx.config import is_int

ACTION_MODES = ("joint", "cartesian")
REACH_SHAPES = ("linear", "tanh")
SOLVERS = ("newton", "cg")  # MuJoCo's constraint solvers (GraspConfig.solver)
PRECISIONS = ("default", "high", "highest")  # jax's matmul precisions for the physics (GraspConfig.physics_precision)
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
  # into the object on first contact: about 1 cm per face at 1, 0.4 cm at 20.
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
  # gripper's touch sensors give). Off by default: it does not help a worker that grips and never lifts.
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
    for f in dataclasses.fields(self):  # inf and nan pass the range checks below
      values = getattr(self, f.name) if isinstance(getattr(self, f.name), tuple) else (getattr(self, f.name),)
      if any(isinstance(v, float) and not np.isfinite(v) for v in values):
        raise ValueError(f"env.{f.name}={getattr(self, f.name)!r} is invalid: must be finite")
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
