"""The paper's sub-task rewards (eq. 15, 16), their blend (eq. 17) and the alpha bias (section 4).

Pure jnp functions of arrays: every argument broadcasts over leading batch dimensions, positions
carry the xyz coordinate in their last axis.
"""

import jax.numpy as jnp


def distance(a: jnp.ndarray, b: jnp.ndarray) -> jnp.ndarray:
  """Euclidean distance over the last axis, [...]."""
  return jnp.linalg.norm(a - b, axis=-1)


def shaped(d: jnp.ndarray, scale: float | None = None) -> jnp.ndarray:
  """A distance as the rewards use it: d itself (scale None, the paper), or tanh(scale d) - 1, which
  is steep near 0 and saturates far away (the reach shaping of MuJoCo Playground's manipulation tasks).

  The -1 makes the shaped term 0 far away instead of -1: eq. 15 becomes 1 - tanh(scale d) in [0, 1].
  A constant changes no optimal policy of a fixed-length episode, but a reward near -1 on every step
  gives value targets near -1 / (1 - gamma), which the critic needs hundreds of updates to reach while
  the advantages are noise (measured: no learning in 300k CPU steps with it).
  """
  return d if scale is None else jnp.tanh(scale * d) - 1.0


def reacher_reward(hand_pos: jnp.ndarray, object_pos: jnp.ndarray, scale: float | None = None) -> jnp.ndarray:
  """Eq. 15: r_reacher = -d(H, C) (or 1 - tanh(scale d) with a shaping scale)."""
  return -shaped(distance(hand_pos, object_pos), scale)


def gripper_reward(
    hand_pos: jnp.ndarray,
    object_pos: jnp.ndarray,
    finger1_pos: jnp.ndarray,
    finger2_pos: jnp.ndarray,
    c1: float,
    c2: float,
    c3: float,
    eps: float,
    scale: float | None = None,
    close_radius: float | None = None,
    open_width: float = 0.0,
) -> jnp.ndarray:
  """Eq. 16: r_gripper = c1 d(H, C) + c2 1[d(H, C) < eps] + c3 d(FT1, FT2), with c1, c3 < 0 < c2.

  Beyond the paper: `scale` shapes d(H, C) as in `shaped`; with `close_radius`, the claw term becomes
  c3 (d(FT1, FT2) - open_width) within that distance of the object and 0 farther away: closing pays
  only at the object, and an open claw costs nothing anywhere. (As written, eq. 16 charges an open
  claw everywhere, which shifts r_gripper against r_reacher by an amount that a worker trained on the
  blend sees as noise whenever alpha changes.)
  """
  d = distance(hand_pos, object_pos)
  width = distance(finger1_pos, finger2_pos)
  if close_radius is not None:
    width = jnp.where(d < close_radius, width - open_width, 0.0)
  return c1 * shaped(d, scale) + c2 * (d < eps).astype(d.dtype) + c3 * width


def blend_rewards(alpha: jnp.ndarray, r_reacher: jnp.ndarray, r_gripper: jnp.ndarray) -> jnp.ndarray:
  """Eq. 17: r = alpha r_reacher + (1 - alpha) r_gripper."""
  return alpha * r_reacher + (1.0 - alpha) * r_gripper


def blend_subtasks(weights: jnp.ndarray, rewards: jnp.ndarray) -> jnp.ndarray:
  """K-sub-task form of eq. 17: weights on the simplex [..., K] times rewards [..., K] -> [...].

  With K = 2 and weights (alpha, 1 - alpha) it equals `blend_rewards`.
  """
  return jnp.sum(weights * rewards, axis=-1)


def alpha_to_weights(alpha: jnp.ndarray) -> jnp.ndarray:
  """The two-sub-task simplex point (alpha, 1 - alpha), [...] -> [..., 2]."""
  return jnp.stack([alpha, 1.0 - alpha], axis=-1)


def biased_weights(weights: jnp.ndarray, t: jnp.ndarray, bias_after: int, bias: float) -> jnp.ndarray:
  """Section 4's bias for K sub-tasks, [..., K]: from step N on, weight b moves from the earlier sub-tasks to
  the later ones. Each cumulative weight of the first k < K sub-tasks falls by b, floored at 0:
  F'_k = max(F_k - b, 0), F'_K = 1, and w'_k = F'_k - F'_(k-1). For K = 2 the first weight is
  max(alpha - b, 0), exactly `biased_alpha`; the K-th weight takes what the others give up.
  """
  cdf = jnp.cumsum(weights[..., :-1], axis=-1)
  shifted = jnp.maximum(cdf - bias, 0.0)
  shifted = jnp.concatenate([shifted, jnp.ones_like(shifted[..., :1])], axis=-1)
  moved = jnp.diff(shifted, axis=-1, prepend=jnp.zeros_like(shifted[..., :1]))
  return jnp.where((t < bias_after)[..., None], weights, moved)


def biased_alpha(alpha: jnp.ndarray, t: jnp.ndarray, bias_after: int, bias: float) -> jnp.ndarray:
  """Section 4: alpha' = alpha if t < N else max(alpha - b, 0).

  `t` counts environment steps since the episode start (the paper writes n >= N with n counting
  manager decisions; with 500-step episodes and tau >= 5 there are at most 100 decisions, so that
  bias would never fire). `bias = 0` turns the bias off.
  """
  return jnp.where(t < bias_after, alpha, jnp.maximum(alpha - bias, 0.0))
