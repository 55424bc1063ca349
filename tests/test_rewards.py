"""The paper's reward functions (eq. 15-17) and alpha bias (section 4) against hand-worked numbers."""

import jax.numpy as jnp
import numpy as np
import pytest

from hrl_mjx import rewards

H = jnp.array([0.0, 0.0, 0.0])
C_NEAR = jnp.array([0.003, 0.004, 0.0])  # d = 0.005
C_FAR = jnp.array([0.3, 0.4, 0.0])  # d = 0.5
FT1, FT2 = jnp.array([0.0, 0.03, 0.0]), jnp.array([0.0, -0.03, 0.0])  # d(FT1, FT2) = 0.06


def test_reacher_is_minus_distance():
  assert float(rewards.reacher_reward(H, C_FAR)) == pytest.approx(-0.5)
  assert float(rewards.reacher_reward(C_NEAR, H)) == pytest.approx(-0.005)


@pytest.mark.parametrize("obj, expected", [
    (C_FAR, -1.0 * 0.5 + 0.0 + -2.0 * 0.06),  # outside eps: no indicator
    (C_NEAR, -1.0 * 0.005 + 1.5 + -2.0 * 0.06),  # inside eps: + c2
])
def test_gripper_reward_by_hand(obj, expected):
  r = rewards.gripper_reward(H, obj, FT1, FT2, c1=-1.0, c2=1.5, c3=-2.0, eps=0.02)
  assert float(r) == pytest.approx(expected, abs=1e-6)


def test_gripper_indicator_is_strict():
  at_eps = jnp.array([0.02, 0.0, 0.0])
  r = rewards.gripper_reward(H, at_eps, FT1, FT1, c1=-1.0, c2=1.0, c3=-1.0, eps=0.02)
  assert float(r) == pytest.approx(-0.02)  # d == eps is not "< eps"


def test_tanh_shaping_and_close_radius_by_hand():
  """Beyond the paper: d(H, C) through tanh(scale d); closing pays only within close_radius."""
  assert float(rewards.reacher_reward(H, C_FAR, scale=10.0)) == pytest.approx(1 - np.tanh(5.0), abs=1e-6)
  assert float(rewards.reacher_reward(H, C_NEAR, scale=10.0)) == pytest.approx(1 - np.tanh(0.05), rel=1e-5)
  kw = dict(c1=-1.0, c2=1.5, c3=-2.0, eps=0.02, scale=10.0, close_radius=0.03, open_width=0.09)
  near = rewards.gripper_reward(H, C_NEAR, FT1, FT2, **kw)  # inside the radius: closing by 3 cm pays
  assert float(near) == pytest.approx(1 - np.tanh(0.05) + 1.5 - 2.0 * (0.06 - 0.09), rel=1e-5)
  far = rewards.gripper_reward(H, C_FAR, FT1, FT1, **kw)  # closed far away: no pay for it
  assert float(far) == pytest.approx(1 - np.tanh(5.0), abs=1e-6)
  assert float(rewards.gripper_reward(H, C_FAR, FT1, FT2, **kw)) == float(far)  # nor a cost for open


def test_rewards_broadcast_over_batch():
  hand = jnp.zeros((4, 3, 3))
  obj = jnp.broadcast_to(C_FAR, (4, 3, 3))
  assert rewards.reacher_reward(hand, obj).shape == (4, 3)
  r = rewards.gripper_reward(hand, obj, FT1, FT2, -1.0, 1.0, -1.0, 0.02)
  np.testing.assert_allclose(r, np.full((4, 3), -0.5 - 0.06), rtol=1e-6)


def test_blend_is_eq17_and_matches_k_form():
  alpha = jnp.array([0.0, 0.25, 1.0])
  rr, rg = jnp.array([-1.0, -2.0, -3.0]), jnp.array([4.0, 8.0, 12.0])
  np.testing.assert_allclose(rewards.blend_rewards(alpha, rr, rg), [4.0, 0.25 * -2 + 0.75 * 8, -3.0])
  k_form = rewards.blend_subtasks(rewards.alpha_to_weights(alpha), jnp.stack([rr, rg], -1))
  np.testing.assert_allclose(k_form, rewards.blend_rewards(alpha, rr, rg), rtol=1e-6)


@pytest.mark.parametrize("t, expected", [(99, 0.7), (100, 0.2), (101, 0.2), (400, 0.2)])
def test_biased_alpha_before_at_after(t, expected):
  assert float(rewards.biased_alpha(jnp.float32(0.7), t, bias_after=100, bias=0.5)) == pytest.approx(expected)


def test_biased_alpha_floors_at_zero_and_zero_bias_is_off():
  assert float(rewards.biased_alpha(jnp.float32(0.3), 200, 100, 0.5)) == 0.0
  assert float(rewards.biased_alpha(jnp.float32(0.3), 200, 100, 0.0)) == pytest.approx(0.3)
