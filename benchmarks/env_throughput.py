"""Raw steps per second of jitted, vmapped GraspEnv.step inside a lax.scan: the physics ceiling.

    python benchmarks/env_throughput.py --envs 16 64 256          # CPU
    python benchmarks/env_throughput.py --envs 1024 4096 16384    # GPU
"""

import os
import sys

import jax

sys.path.insert(0, os.path.dirname(__file__))
from common import ArgumentParser, check_out_file, integer, report, timed  # noqa: E402

from hrl_mjx.tasks.grasp import GraspEnv  # noqa: E402


def make_rollout(env: GraspEnv, num_envs: int, steps: int):
  """A jitted function: reset num_envs envs, then `steps` vmapped steps with random actions."""

  @jax.jit
  def rollout(key):
    state = jax.vmap(env.reset)(jax.random.split(key, num_envs))

    def body(carry, _):
      state, key = carry
      key, sub = jax.random.split(key)
      action = jax.random.uniform(sub, (num_envs, env.action_size), minval=-1, maxval=1)
      state = jax.vmap(env.step)(state, action)
      return (state, key), None

    (state, _), _ = jax.lax.scan(body, (state, key), None, length=steps)
    return state.reward.sum()

  return rollout


def measure(env: GraspEnv, num_envs: int, steps: int, repeats: int = 2) -> dict:
  rollout = make_rollout(env, num_envs, steps)
  key = jax.random.PRNGKey(0)
  _, first = timed(rollout, key)  # compile + one run
  best = min(timed(rollout, jax.random.fold_in(key, i))[1] for i in range(repeats))
  return {"envs": num_envs, "steps": steps, "compile_s": round(first - best, 2),
          "run_s": round(best, 3), "steps_per_s": round(num_envs * steps / best, 1)}


def main(argv=None):
  p = ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--envs", type=integer(1), nargs="+", default=[16, 64, 256])
  p.add_argument("--steps", type=integer(1), default=100, help="scan length (control steps)")
  p.add_argument("--out", default=None, help="JSON path (default benchmarks/results/env_throughput_<platform>.json)")
  args = p.parse_args(argv)
  check_out_file(args.out)
  env = GraspEnv()
  rows = []
  for n in args.envs:  # one row at a time, so a run cut by a time limit still shows what it measured
    rows.append(measure(env, n, args.steps))
    print(rows[-1], flush=True)
  report("env_throughput", rows, args.out, substeps=env.config.n_substeps)
  return rows


if __name__ == "__main__":
  main()
