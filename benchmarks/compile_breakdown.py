"""Where the compile time of a training iteration goes: trace + lower and XLA compile, timed apart,
for the raw physics scan, the rollout alone, and the flat and hierarchical iterations.

    python benchmarks/compile_breakdown.py                 # CPU or GPU, 64 envs
    python benchmarks/compile_breakdown.py --envs 4096     # the GPU size of benchmarks/throughput.py

The persistent compilation cache is not used here (every row compiles from scratch). The HLO size
(characters of the lowered module) shows how much program each stage adds.
"""

import dataclasses
import os
import sys
import time

import jax

sys.path.insert(0, os.path.dirname(__file__))
from common import ArgumentParser, check_out_file, flag_error, integer, refuse, report  # noqa: E402

from hrl_mjx.config import TrainConfig  # noqa: E402
from hrl_mjx.tasks.grasp import GraspEnv  # noqa: E402
from hrl_mjx.trainer import make_trainer  # noqa: E402


def lower_and_compile(fn, *args) -> dict:
  start = time.perf_counter()
  lowered = jax.jit(fn).lower(*args)
  lowered_at = time.perf_counter()
  lowered.compile()
  return {"trace_lower_s": round(lowered_at - start, 2), "compile_s": round(time.perf_counter() - lowered_at, 2),
          "hlo_chars": len(lowered.as_text())}


def main(argv=None):
  p = ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--envs", type=integer(1), default=64)
  p.add_argument("--tau", type=integer(1), default=20)
  p.add_argument("--windows", type=integer(1), default=4)
  p.add_argument("--action-mode", default="joint", choices=["joint", "cartesian"])
  p.add_argument("--out", default=None, help="JSON path (default benchmarks/results/compile_breakdown_<platform>.json)")
  args = p.parse_args(argv)
  cfg = TrainConfig(envs=args.envs, tau=args.tau, windows_per_iter=args.windows, mode="flat")
  try:
    cfg.validate()
  except ValueError as e:
    refuse(flag_error(e, {"envs": "--envs", "tau": "--tau", "windows_per_iter": "--windows"}))
  check_out_file(args.out)
  env = GraspEnv(action_mode=args.action_mode)
  steps = args.tau * args.windows
  flat = make_trainer(env, cfg)
  state = jax.jit(flat.init)(jax.random.PRNGKey(0))

  def raw(ts):  # the physics alone: the same scan length, uniform random actions
    def body(s, k):
      a = jax.random.uniform(k, (cfg.envs, env.action_size), minval=-1.0, maxval=1.0)
      return jax.vmap(env.step)(s, a), ()
    return jax.lax.scan(body, ts.runner.env_state, jax.random.split(ts.key, steps))[0]

  def rollout(ts):
    return flat.rollout(ts.worker_params, ts.manager_params, ts.normalizer, ts.runner, ts.key)

  hier = make_trainer(env, dataclasses.replace(cfg, mode="hierarchical"))
  hier_state = jax.jit(hier.init)(jax.random.PRNGKey(0))
  rows = [{"stage": "raw env.step scan", **lower_and_compile(raw, state)},
          {"stage": "rollout (flat)", **lower_and_compile(rollout, state)},
          {"stage": "flat iteration", **lower_and_compile(flat.iteration, state)},
          {"stage": "hierarchical iteration", **lower_and_compile(hier.iteration, hier_state)}]
  report("compile_breakdown", rows, args.out, envs=args.envs, tau=args.tau, windows=args.windows,
         action_mode=args.action_mode)
  return rows


if __name__ == "__main__":
  main()
