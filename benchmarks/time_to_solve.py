"""Time to a working policy: per seed, the training wall-clock and env steps at which deterministic success
first reaches a target, and the final success.

    python3 benchmarks/time_to_solve.py --seeds 4                                     # GPU: experiment=solve
    python3 benchmarks/time_to_solve.py --seeds 4 experiment=solve mode=flat          # flat PPO, same preset
    python benchmarks/time_to_solve.py --quick --out /tmp/time_to_solve.json          # CPU smoke: tiny sizes

The seeds train at once in one vmapped program (tau_sweep's chunk_program), in chunks of --eval-every env
steps per seed; after each chunk every seed plays --eval-episodes deterministic episodes from home starts.
The clock counts compiling and training: the evaluations run outside it and are timed apart (eval_s), as
is the final evaluation over --final-episodes. Training stops once every seed has reached --target
(--full trains the whole budget). The table goes to stdout, rows and each evaluation to --out (default
benchmarks/results/time_to_solve_<platform>.json).
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time

sys.path.insert(0, os.path.dirname(__file__))
from common import ArgumentParser, QUICK_HELP, check_out_file, fill_sizes, integer, refuse, report, sizes_help  # noqa: E402
from tau_sweep import chunk_program, chunk_sizes  # noqa: E402

# CPU smoke sizes on top of the preset: 8 envs, 40-step episodes, small networks.
QUICK = ["envs=8", "env.episode_length=40", "algo.worker_hidden=[32,32]", "algo.manager_hidden=[16]",
         "algo.num_minibatches=2", "total_steps=3200"]
SIZES = {"eval_every": 250_000, "eval_episodes": 256, "final_episodes": 1024}
QUICK_SIZES = {"eval_every": 800, "eval_episodes": 4, "final_episodes": 8}


def train_until(train, evaluate, states, sizes, target: float, full: bool = False, on_eval=None):
  """Train `states` chunk by chunk (`train(states, n)` runs n iterations), evaluating after each chunk
  (`evaluate(states)` -> success per seed); the clock counts train alone. Stops after the chunk where every
  seed has reached `target`, unless `full`. Returns (states, history: one dict per evaluation with its
  iterations done, train_s so far and success per seed, eval_s: the evaluations' time)."""
  import numpy as np

  history, done, train_s, eval_s = [], 0, 0.0, 0.0
  for n in sizes:
    start = time.perf_counter()
    states = train(states, n)
    train_s += time.perf_counter() - start
    done += n
    start = time.perf_counter()
    success = [float(x) for x in np.asarray(evaluate(states))]
    eval_s += time.perf_counter() - start
    history.append({"iterations": done, "train_s": train_s, "success": success})
    if on_eval is not None:
      on_eval(history[-1])
    if not full and all(x >= target for x in success):
      break
  return states, history, eval_s


def first_reached(history: list[dict], seed: int, target: float) -> dict | None:
  """The first evaluation at which seed index `seed` reached `target`, or None."""
  return next((h for h in history if h["success"][seed] >= target), None)


def main(argv=None):
  from hrl_mjx.evaluate import MAX_EPISODES

  p = ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--seeds", type=integer(1), default=4)
  p.add_argument("--first-seed", type=integer(0), default=0, help="seeds are first-seed .. first-seed + seeds - 1")
  p.add_argument("--target", type=float, default=0.95, help="deterministic success to reach, in (0, 1]")
  p.add_argument("--eval-every", type=integer(1), help="env steps per seed between evaluations, "
                 + sizes_help(SIZES, QUICK_SIZES, "eval_every"))
  for dest, what in (("eval_episodes", "at each evaluation"), ("final_episodes", "of the final evaluation")):
    p.add_argument("--" + dest.replace("_", "-"), type=integer(1, MAX_EPISODES),
                   help=f"episodes per seed {what}, " + sizes_help(SIZES, QUICK_SIZES, dest))
  p.add_argument("--full", action="store_true", help="train the whole budget, also once every seed is there")
  p.add_argument("--quick", action="store_true", help=QUICK_HELP)
  p.add_argument("--out", help="JSON path (default: benchmarks/results/time_to_solve_<platform>.json)")
  p.add_argument("overrides", nargs="*", help="config overrides, on top of experiment=solve unless they name an experiment")
  args = p.parse_args(argv)
  fill_sizes(args, SIZES, QUICK_SIZES)
  if not 0.0 < args.target <= 1.0:
    refuse(f"--target {args.target}: allowed is a number in (0, 1]")
  if args.first_seed + args.seeds > 2**63:
    refuse(f"--first-seed {args.first_seed}: the last seed must be at most 2**63 - 1")
  check_out_file(args.out)

  from hrl_mjx import tasks
  from hrl_mjx.cli import UsageError
  from hrl_mjx.train import build_configs, compose, enable_compilation_cache

  preset = [] if any(o.startswith("experiment=") for o in args.overrides) else ["experiment=solve"]
  overrides = preset + (QUICK if args.quick else []) + args.overrides  # the command line's overrides win
  try:
    cfg = compose(overrides)
    train_cfg, env_cfg = build_configs(cfg)
  except UsageError as e:
    refuse(e)
  if train_cfg.num_iterations < 1:
    refuse(f"total_steps={train_cfg.total_steps} is invalid: must be at least one iteration "
           f"({train_cfg.steps_per_iter} env steps)")

  import jax
  import numpy as np

  from hrl_mjx.trainer import make_trainer

  enable_compilation_cache()
  make_env = tasks.get(cfg.get("task") or "grasp").make_env
  trainer = make_trainer(make_env(env_cfg), train_cfg)
  starts = {k: 0.0 for k in ("near_start", "held_start") if getattr(env_cfg, k, 0.0) != 0.0}
  home = make_trainer(make_env(dataclasses.replace(env_cfg, **starts)), train_cfg) if starts else trainer
  ids = list(range(args.first_seed, args.first_seed + args.seeds))
  stack = lambda trees: jax.tree.map(lambda *x: jax.numpy.stack(x), *trees)  # noqa: E731
  states = stack([trainer.init(jax.random.PRNGKey(s)) for s in ids])
  per_iter = train_cfg.steps_per_iter
  sizes = chunk_sizes(train_cfg.num_iterations, max(1, args.eval_every // per_iter))

  start = time.perf_counter()
  program = chunk_program(trainer, max(sizes)).lower(states, np.int32(0)).compile()
  compile_s = time.perf_counter() - start
  keys = jax.numpy.stack([jax.random.fold_in(jax.random.PRNGKey(12345), s) for s in ids])  # the same starts each time

  def success_of(episodes):
    play = lambda s, k: home.evaluate(s, k, episodes)[0].info["success"][-1].mean()  # noqa: E731
    return jax.jit(jax.vmap(play))

  check = success_of(args.eval_episodes)
  train = lambda s, n: jax.block_until_ready(program(s, np.int32(n))[0])  # noqa: E731

  def show(h):
    rates = " ".join(f"{x:.1%}" for x in h["success"])
    print(f"{h['iterations'] * per_iter:>12,} steps/seed  {compile_s + h['train_s']:7.1f} s  success {rates}", flush=True)

  states, history, eval_s = train_until(train, lambda s: check(s, keys), states, sizes, args.target, args.full, show)
  start = time.perf_counter()
  final = np.asarray(success_of(args.final_episodes)(states, keys))
  final_eval_s = time.perf_counter() - start
  rows = []
  for i, s in enumerate(ids):
    hit = first_reached(history, i, args.target)
    rows.append({"seed": s, "final_success": round(float(final[i]), 4),
                 "reached_target_s": None if hit is None else round(compile_s + hit["train_s"], 1),
                 "reached_target_steps": None if hit is None else hit["iterations"] * per_iter})
  trained = history[-1]
  meta = {"overrides": overrides, "target": args.target, "eval_every": args.eval_every,
          "eval_episodes": args.eval_episodes, "final_episodes": args.final_episodes, "seeds": len(ids),
          "compile_s": round(compile_s, 1), "train_s": round(trained["train_s"], 1), "eval_s": round(eval_s, 1),
          "final_eval_s": round(final_eval_s, 1), "env_steps_per_seed": trained["iterations"] * per_iter,
          "steps_per_s": round(trained["iterations"] * per_iter * len(ids) / trained["train_s"], 1),
          "evaluations": [{"env_steps": h["iterations"] * per_iter, "train_incl_compile_s": round(compile_s + h["train_s"], 2),
                           "success": h["success"]} for h in history]}
  print(f"compile {compile_s:.1f} s, training {trained['train_s']:.1f} s ({meta['steps_per_s']:,.0f} steps/s, all seeds), "
        f"evaluations {eval_s:.1f} s apart")
  path = report("time_to_solve", rows, args.out, quick=args.quick, **meta)
  return rows, path


if __name__ == "__main__":
  main()
