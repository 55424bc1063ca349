"""brax's own PPO trains GraspEnv unmodified: our yardstick for later speed comparisons."""

import functools

import numpy as np

from benchmarks import brax_compat
from hrl_mjx.envs import GraspEnv


def test_brax_ppo_train_runs():
  brax_compat.install()  # brax 0.14.2 calls jax.device_put_replicated, removed in jax 0.10
  from brax.training.agents.ppo import networks as ppo_networks
  from brax.training.agents.ppo import train as ppo

  _, params, metrics = ppo.train(
      environment=GraspEnv(episode_length=20), num_timesteps=160, episode_length=20, num_envs=4,
      batch_size=4, num_minibatches=1, unroll_length=5, num_updates_per_batch=1, num_evals=2,
      num_eval_envs=4, seed=0,
      network_factory=functools.partial(ppo_networks.make_ppo_networks, policy_hidden_layer_sizes=(16,),
                                        value_hidden_layer_sizes=(16,)))
  assert np.isfinite(metrics["eval/episode_reward"])
  assert metrics["eval/episode_hand_object_dist"] > 0  # our metrics reach brax's evaluator
