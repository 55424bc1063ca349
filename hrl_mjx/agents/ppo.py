"""GAE (paper eq. 11) and the clipped PPO objective (eq. 14), shared by the manager and the worker.

Arrays are time-major: [T, B] for rollout data.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


def compute_gae(rewards, values, next_values, terminations, dones, gamma, lam):
  """GAE(gamma, lambda) advantages and returns, all [T, B].

  `next_values` is V(s_{t+1}) of the state each step reached, before any reset, so a time-out
  (done but not terminated) bootstraps from it while a termination does not. `dones` cuts the
  advantage recursion at every episode end; `gamma` may be a scalar or [T, B].
  """
  gamma = jnp.broadcast_to(jnp.asarray(gamma, rewards.dtype), rewards.shape)
  deltas = rewards + gamma * next_values * (1.0 - terminations) - values

  def backward(next_adv, xs):
    delta, done, g = xs
    adv = delta + g * lam * (1.0 - done) * next_adv
    return adv, adv

  _, adv = jax.lax.scan(backward, jnp.zeros_like(rewards[0]), (deltas, dones, gamma), reverse=True)
  return adv, adv + values


class LossTerms(NamedTuple):
  total_loss: jax.Array
  policy_loss: jax.Array
  value_loss: jax.Array
  entropy: jax.Array
  approx_kl: jax.Array
  clip_frac: jax.Array


def masked_mean(x, mask):
  return jnp.sum(x * mask) / jnp.maximum(jnp.sum(mask), 1.0)


def ppo_loss(log_prob, old_log_prob, advantages, value, old_value, returns, entropy, mask,
             clip_eps: float, vf_coef: float, ent_coef: float, value_clip: float | None = None) -> LossTerms:
  """Eq. 14 as a loss to minimise, plus value and entropy terms; means over entries where mask = 1.

  policy = -E[min(r A, clip(r, 1-eps, 1+eps) A)], r = exp(log_prob - old_log_prob);
  value = 0.5 E[(V - R)^2] (with PPO2-style clipping around old_value if value_clip is set);
  total = policy + vf_coef value - ent_coef entropy.
  """
  ratio = jnp.exp(log_prob - old_log_prob)
  surrogate = jnp.minimum(ratio * advantages, jnp.clip(ratio, 1 - clip_eps, 1 + clip_eps) * advantages)
  policy = -masked_mean(surrogate, mask)
  v_err = (value - returns) ** 2
  if value_clip is not None:
    clipped = old_value + jnp.clip(value - old_value, -value_clip, value_clip)
    v_err = jnp.maximum(v_err, (clipped - returns) ** 2)
  value_loss = 0.5 * masked_mean(v_err, mask)
  ent = masked_mean(entropy, mask)
  log_ratio = log_prob - old_log_prob
  approx_kl = masked_mean(jnp.exp(log_ratio) - 1 - log_ratio, mask)
  clip_frac = masked_mean((jnp.abs(ratio - 1) > clip_eps).astype(jnp.float32), mask)
  total = policy + vf_coef * value_loss - ent_coef * ent
  return LossTerms(total, policy, value_loss, ent, approx_kl, clip_frac)


def normalize_advantages(adv, mask):
  mean = masked_mean(adv, mask)
  std = jnp.sqrt(masked_mean((adv - mean) ** 2, mask))
  return (adv - mean) / (std + 1e-8)
