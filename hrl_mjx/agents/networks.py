"""Manager and worker networks and their action distributions.

Worker: a Gaussian over raw actions with a state-independent log std (CleanRL's continuous PPO);
the env clips actions to [-1, 1]; its mean optionally bounded to [-1, 1] by a tanh. Manager: a Beta distribution over alpha in (0, 1), a proper
bounded distribution with an exact log-probability; or, for a hard choice between the two sub-tasks
(Klimek et al.), a Bernoulli over alpha in {0, 1}. Over K > 2 sub-tasks the manager's action is a point of
the K-simplex (Dirichlet) or one sub-task's index (categorical). Each level has its own actor and critic.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
from jax.scipy import special

ALPHA_EPS = 1e-4  # Beta samples are kept this far inside (0, 1) so log-probs stay finite


class MLP(nn.Module):
  """Fully connected net with swish activations (brax's default) and a linear head."""

  hidden: Sequence[int]
  out: int
  head_scale: float = 1.0

  @nn.compact
  def __call__(self, x):
    for size in self.hidden:
      x = nn.swish(nn.Dense(size, kernel_init=nn.initializers.orthogonal(jnp.sqrt(2.0)))(x))
    return nn.Dense(self.out, kernel_init=nn.initializers.orthogonal(self.head_scale))(x)


class GaussianActor(nn.Module):
  """mean_bound: tanh keeps the mean inside the env's action box [-1, 1]; linear (CleanRL) leaves it
  free, and a mean beyond the box, where the env clips every action alike, can drift without bound
  (measured: |mean| in the hundreds and approx KL in the thousands when a grasp run collapsed).

  log_std_min: a floor under each action's log std (as SAC's LOG_STD_MIN, brax's min_std); the
  parameter may sink below it, but the policy then acts, and is scored, at the floor. None: no floor."""

  hidden: Sequence[int]
  action_size: int
  init_log_std: float = -0.5
  mean_bound: str = "linear"
  log_std_min: float | None = None

  @nn.compact
  def __call__(self, obs):
    mean = MLP(self.hidden, self.action_size, head_scale=0.01)(obs)
    if self.mean_bound == "tanh":
      mean = jnp.tanh(mean)
    log_std = self.param("log_std", nn.initializers.constant(self.init_log_std), (self.action_size,))
    if self.log_std_min is not None:
      log_std = jnp.maximum(log_std, self.log_std_min)
    return mean, jnp.broadcast_to(log_std, mean.shape)


class BetaActor(nn.Module):
  """Concentrations (a, b) = 1 + softplus(net(obs)) > 1: a unimodal Beta over alpha."""

  hidden: Sequence[int]

  @nn.compact
  def __call__(self, obs):
    out = MLP(self.hidden, 2, head_scale=0.01)(obs)
    conc = 1.0 + jax.nn.softplus(out)
    return conc[..., 0], conc[..., 1]


class DirichletActor(nn.Module):
  """Concentrations c_k = 1 + softplus(net(obs)_k) > 1, [..., K]: a unimodal Dirichlet over the K-simplex."""

  hidden: Sequence[int]
  k: int

  @nn.compact
  def __call__(self, obs):
    return 1.0 + jax.nn.softplus(MLP(self.hidden, self.k, head_scale=0.01)(obs))


class CategoricalActor(nn.Module):
  """K logits: a hard choice of one sub-task (Klimek et al. over K skills)."""

  hidden: Sequence[int]
  k: int

  @nn.compact
  def __call__(self, obs):
    return MLP(self.hidden, self.k, head_scale=0.01)(obs)


class BernoulliActor(nn.Module):
  """The logit of P(alpha = 1): a hard choice of the reacher (1) or the gripper (0)."""

  hidden: Sequence[int]

  @nn.compact
  def __call__(self, obs):
    return MLP(self.hidden, 1, head_scale=0.01)(obs)[..., 0]


class Critic(nn.Module):
  hidden: Sequence[int]

  @nn.compact
  def __call__(self, obs):
    return MLP(self.hidden, 1)(obs)[..., 0]


# --- distributions -------------------------------------------------------------------------

def gaussian_sample(key, mean, log_std):
  return mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape)


def gaussian_log_prob(x, mean, log_std):
  z = (x - mean) * jnp.exp(-log_std)
  return jnp.sum(-0.5 * z**2 - log_std - 0.5 * jnp.log(2 * jnp.pi), axis=-1)


def gaussian_entropy(log_std):
  return jnp.sum(log_std + 0.5 * jnp.log(2 * jnp.pi * jnp.e), axis=-1)


def beta_sample(key, a, b):
  return jnp.clip(jax.random.beta(key, a, b), ALPHA_EPS, 1.0 - ALPHA_EPS)


def beta_log_prob(x, a, b):
  x = jnp.clip(x, ALPHA_EPS, 1.0 - ALPHA_EPS)
  return (a - 1) * jnp.log(x) + (b - 1) * jnp.log1p(-x) - special.betaln(a, b)


def beta_entropy(a, b):
  return (special.betaln(a, b) - (a - 1) * special.digamma(a) - (b - 1) * special.digamma(b)
          + (a + b - 2) * special.digamma(a + b))


def beta_mean(a, b):
  return a / (a + b)


def dirichlet_sample(key, c):
  w = jnp.clip(jax.random.dirichlet(key, c), ALPHA_EPS, 1.0)
  return w / jnp.sum(w, axis=-1, keepdims=True)


def dirichlet_log_prob(w, c):
  w = jnp.clip(w, ALPHA_EPS, 1.0)
  return (jnp.sum((c - 1) * jnp.log(w), axis=-1) + special.gammaln(jnp.sum(c, axis=-1))
          - jnp.sum(special.gammaln(c), axis=-1))


def dirichlet_entropy(c):
  c0, k = jnp.sum(c, axis=-1), c.shape[-1]
  log_b = jnp.sum(special.gammaln(c), axis=-1) - special.gammaln(c0)
  return log_b + (c0 - k) * special.digamma(c0) - jnp.sum((c - 1) * special.digamma(c), axis=-1)


def dirichlet_mean(c):
  return c / jnp.sum(c, axis=-1, keepdims=True)


def categorical_sample(key, logits):
  return jax.random.categorical(key, logits).astype(jnp.int32)


def categorical_log_prob(x, logits):
  return jnp.take_along_axis(jax.nn.log_softmax(logits), x[..., None].astype(jnp.int32), axis=-1)[..., 0]


def categorical_entropy(logits):
  logp = jax.nn.log_softmax(logits)
  return -jnp.sum(jnp.exp(logp) * logp, axis=-1)


def bernoulli_sample(key, logit):
  return jax.random.bernoulli(key, jax.nn.sigmoid(logit)).astype(jnp.float32)


def bernoulli_log_prob(x, logit):
  return x * jax.nn.log_sigmoid(logit) + (1.0 - x) * jax.nn.log_sigmoid(-logit)


def bernoulli_entropy(logit):
  p = jax.nn.sigmoid(logit)
  return -(p * jax.nn.log_sigmoid(logit) + (1.0 - p) * jax.nn.log_sigmoid(-logit))


# --- one factory per policy level ------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Level:
  """One policy level: init and pure apply functions over a {'actor', 'critic'} param dict.

  `dist(params, obs)` gives the distribution parameters, `sample(key, dist)`, `mode(dist)`,
  `log_prob(action, dist)` and `entropy(dist)` act on them, `value(params, obs)` is the critic.
  """

  init: Callable
  dist: Callable
  value: Callable
  sample: Callable
  mode: Callable
  log_prob: Callable
  entropy: Callable


def _level(actor: nn.Module, critic: nn.Module, obs_size: int, **fns) -> Level:
  def init(key):
    k1, k2 = jax.random.split(key)
    dummy = jnp.zeros((1, obs_size))
    return {"actor": actor.init(k1, dummy), "critic": critic.init(k2, dummy)}

  return Level(init=init, dist=lambda p, obs: actor.apply(p["actor"], obs),
               value=lambda p, obs: critic.apply(p["critic"], obs), **fns)


def make_worker(obs_size: int, action_size: int, hidden: Sequence[int], init_log_std: float = -0.5,
                mean_bound: str = "linear", log_std_min: float | None = None) -> Level:
  return _level(
      GaussianActor(tuple(hidden), action_size, init_log_std, mean_bound, log_std_min), Critic(tuple(hidden)), obs_size,
      sample=lambda key, d: gaussian_sample(key, *d),
      mode=lambda d: d[0],
      log_prob=lambda x, d: gaussian_log_prob(x, *d),
      entropy=lambda d: gaussian_entropy(d[1]))


def make_manager(obs_size: int, hidden: Sequence[int], action: str = "beta", k: int = 2) -> Level:
  """action: beta (alpha in (0, 1), the paper) | choice (alpha in {0, 1}, a hard pick), for k = 2 sub-tasks.
  For k > 2 the same choices over the K-simplex: a Dirichlet over the weights (whose first weight, for
  k = 2, has exactly the Beta law of alpha), or a categorical over the K sub-tasks (its action an index)."""
  if k > 2 and action == "choice":
    return _level(
        CategoricalActor(tuple(hidden), k), Critic(tuple(hidden)), obs_size,
        sample=categorical_sample,
        mode=lambda logits: jnp.argmax(logits, axis=-1).astype(jnp.int32),
        log_prob=categorical_log_prob,
        entropy=categorical_entropy)
  if k > 2:
    return _level(
        DirichletActor(tuple(hidden), k), Critic(tuple(hidden)), obs_size,
        sample=dirichlet_sample,
        mode=dirichlet_mean,
        log_prob=dirichlet_log_prob,
        entropy=dirichlet_entropy)
  if action == "choice":
    return _level(
        BernoulliActor(tuple(hidden)), Critic(tuple(hidden)), obs_size,
        sample=bernoulli_sample,
        mode=lambda logit: (logit > 0).astype(jnp.float32),
        log_prob=bernoulli_log_prob,
        entropy=bernoulli_entropy)
  return _level(
      BetaActor(tuple(hidden)), Critic(tuple(hidden)), obs_size,
      sample=lambda key, d: beta_sample(key, *d),
      mode=lambda d: beta_mean(*d),
      log_prob=lambda x, d: beta_log_prob(x, *d),
      entropy=lambda d: beta_entropy(*d))
