"""Training steps per second (compile reported apart) for hierarchical and flat mode, beside the raw
GraspEnv step rate of the same scan length, measured in one process.

    python benchmarks/train_throughput.py --envs 16 64                       # CPU
    python benchmarks/train_throughput.py --envs 1024 4096 --iters 5         # GPU
"""

import argparse
import os
import sys

import jax

sys.path.insert(0, os.path.dirname(__file__))
from common import report, timed  # noqa: E402
from env_throughput import measure as env_measure  # noqa: E402

from hrl_mjx.config import TrainConfig  # noqa: E402
from hrl_mjx.envs import GraspEnv  # noqa: E402
from hrl_mjx.trainer import make_trainer  # noqa: E402


def measure(env, mode: str, num_envs: int, tau: int, windows: int, iters: int, minibatches: int) -> dict:
  cfg = TrainConfig(mode=mode, envs=num_envs, tau=tau, windows_per_iter=windows, num_minibatches=minibatches,
                    episode_length=env.config.episode_length)
  trainer = make_trainer(env, cfg)
  state = jax.jit(trainer.init)(jax.random.PRNGKey(0))
  iteration = jax.jit(trainer.iteration, donate_argnums=0)
  (state, _), first = timed(iteration, state)
  total = 0.0
  for _ in range(iters):
    (state, _), dt = timed(iteration, state)
    total += dt
  per_iter = total / iters
  return {"mode": mode, "envs": num_envs, "steps_per_iter": cfg.steps_per_iter,
          "compile_s": round(first - per_iter, 2), "iter_s": round(per_iter, 3),
          "steps_per_s": round(cfg.steps_per_iter / per_iter, 1)}


def main(argv=None):
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--envs", type=int, nargs="+", default=[16, 64])
  p.add_argument("--tau", type=int, default=20)
  p.add_argument("--windows", type=int, default=4, help="manager decisions per iteration")
  p.add_argument("--iters", type=int, default=3, help="timed iterations after the compiling one")
  p.add_argument("--minibatches", type=int, default=4)
  p.add_argument("--out", default=None)
  args = p.parse_args(argv)
  env = GraspEnv()
  rows = []
  for n in args.envs:
    raw = env_measure(env, n, args.tau * args.windows)
    rows.append({"mode": "raw env.step", "envs": n, "steps_per_iter": n * raw["steps"],
                 "compile_s": raw["compile_s"], "iter_s": raw["run_s"], "steps_per_s": raw["steps_per_s"],
                 "vs_raw": 1.0})
    for mode in ("hierarchical", "flat"):
      row = measure(env, mode, n, args.tau, args.windows, args.iters, args.minibatches)
      row["vs_raw"] = round(row["steps_per_s"] / raw["steps_per_s"], 3)
      rows.append(row)
  report("train_throughput", rows, args.out, tau=args.tau, windows=args.windows)
  return rows


if __name__ == "__main__":
  main()
