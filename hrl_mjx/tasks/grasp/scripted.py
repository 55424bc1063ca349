"""A scripted grasp (move above the object, descend, close, lift): proof that the scene is graspable.

Used by the tests and the examples; a jnp function of the state, so it jits and vmaps like a policy.
"""

import jax.numpy as jnp
from brax.envs.base import State

from hrl_mjx.tasks.grasp.env import NUM_ARM_JOINTS, GraspEnv, arm_ik

# Phase ends in seconds: approach above the object, descend, close the claw, lift.
APPROACH, DESCEND, CLOSE = 1.0, 1.8, 2.3
HOVER, LIFT = 0.08, 0.15


def scripted_action(env: GraspEnv, state: State) -> jnp.ndarray:
  """Action in [-1, 1] of the scripted grasp for one (unbatched) state."""
  data = state.pipeline_state
  t = data.time
  obj = data.site_xpos[env._obj_site]
  # Aim at the object's xy but a fixed height: following its z would chase it upwards while lifting.
  above = jnp.array([obj[0], obj[1], env._obj_rest_z + HOVER])
  start = jnp.asarray(env.config.home_hand)
  w_app = jnp.clip(t / APPROACH, 0.0, 1.0)
  w_desc = jnp.clip((t - APPROACH) / (DESCEND - APPROACH), 0.0, 1.0)
  w_lift = jnp.clip((t - CLOSE) / 1.0, 0.0, 1.0)
  target = (1 - w_app) * start + w_app * above
  target = target + jnp.array([0.0, 0.0, LIFT * w_lift - HOVER * w_desc])
  joints = arm_ik(target)
  lo, hi = env._ctrl_lo[:NUM_ARM_JOINTS], env._ctrl_hi[:NUM_ARM_JOINTS]
  arm = 2.0 * (joints - lo) / (hi - lo) - 1.0
  claw = jnp.where(t < DESCEND, 1.0, -1.0)
  return jnp.clip(jnp.concatenate([arm, claw[None]]), -1.0, 1.0)


def move_hand(env: GraspEnv, step, state: State, goal, claw: float, steps: int) -> State:
  """With action_mode=cartesian: `steps` steps of a batch (step: the jitted, vmapped env.step) that move each hand
  target straight towards goal [B, 3] at up to hand_step a step, the claw at `claw` (-1 shut, +1 open)."""
  import numpy as np

  for _ in range(steps):
    move = np.clip((goal - np.asarray(state.info["hand_target"])) / env.config.hand_step, -1, 1)
    state = step(state, jnp.asarray(np.concatenate([move, np.full((len(move), 1), claw)], 1), jnp.float32))
  return state
