"""Let brax 0.14.2's trainers run on jax >= 0.10.

brax's ppo/sac/apg trainers call `jax.device_put_replicated`, which jax 0.10 removed. To train an
hrl_mjx task with brax's own trainer on current jax:

    from hrl_mjx import brax_compat
    brax_compat.install()  # before brax.training.agents.ppo.train.train(...)

hrl_mjx's own trainer never needs it.
"""

import jax
import jax.numpy as jnp


def _device_put_replicated(x, devices):
  """The removed jax API: stack one copy of x per device along a new leading axis."""
  devices = list(devices)
  sharding = jax.sharding.PositionalSharding(devices) if hasattr(jax.sharding, "PositionalSharding") else None
  stacked = jax.tree.map(lambda a: jnp.stack([jnp.asarray(a)] * len(devices)), x)
  if len(devices) == 1 or sharding is None:
    return jax.device_put(stacked, devices[0])
  return jax.device_put(stacked, sharding.reshape((len(devices),)))


def install() -> None:
  if not hasattr(jax, "device_put_replicated"):
    jax.device_put_replicated = _device_put_replicated
