"""A tiny brax Env for trainer tests: fast to compile, with terminations at chosen steps.

obs = (steps since reset, env's termination step, 1); reward = 1 per step; env b terminates after
`term_at[b]` steps (0: never). It also exposes sub-task rewards first = -1, second = +1 so hierarchical mode runs.
"""

import jax.numpy as jnp
from brax.envs.base import Env, State


class CountingEnv(Env):
  subtask_names = ("first", "second")

  def __init__(self, term_at):
    self.term_at = jnp.asarray(term_at, jnp.float32)

  @property
  def observation_size(self):
    return 3

  @property
  def action_size(self):
    return 1

  @property
  def backend(self):
    return "none"

  def reset(self, rng):
    # vmapped: the env index rides in the key's first word
    idx = rng[0].astype(jnp.int32) % self.term_at.shape[0]
    obs = jnp.array([0.0, self.term_at[idx], 1.0])
    return State(None, obs, jnp.zeros(()), jnp.zeros(()), {}, {"subtask_rewards": {"first": -jnp.ones(()), "second": jnp.ones(())}})

  def step(self, state, action):
    count = state.obs[0] + 1
    done = jnp.where((state.obs[1] > 0) & (count >= state.obs[1]), 1.0, state.done)
    obs = state.obs.at[0].set(count)
    return state.replace(obs=obs, reward=jnp.ones(()), done=done)
