"""The table of experiment=solve over several seeds, with and without the paper's bias, and flat PPO.

    python benchmarks/solve.py --seeds 3 --out runs/solve_seeds        # GPU: 3 seeds x 256 envs in one program per cell
    python benchmarks/solve.py --quick --out /tmp/solve_quick          # CPU smoke: tiny sizes, minutes

Cells, all at the same env, budget (--steps per seed), network sizes and PPO settings:
  solve        experiment=solve: the hierarchical trainer, tau = 10, alpha as the manager picks it
  solve_bias   the same with section 4's bias: alpha' = max(alpha - 0.5, 0) from step 100 of 200
  solve_flat   flat PPO on the env's task reward (no manager, no eq. 17): what the hierarchy buys
As in tau_sweep.py, the seeds of a cell train at once in one vmapped computation, each cell in a fresh
process, and each seed is a run folder under OUT/<cell>/<seed> (`python -m hrl_mjx.render
run_dir=OUT/solve/0`, `python -m hrl_mjx.plots OUT/solve`), evaluated on --eval-episodes deterministic
episodes from the paper's home starts. compile_s + train_s is a cell's training wall-clock, all its
seeds together. The summary goes to OUT/summary.json and, for all cells (no --quick, no --only),
benchmarks/results/solve_<platform>.json.
"""

from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
from common import ArgumentParser, check_out_folder, fill_sizes, integer  # noqa: E402
from tau_sweep import QUICK, check_seeds, report_cells, run_cells, sweep_flags  # noqa: E402

CELLS = {
    "solve": ["experiment=solve"],
    "solve_bias": ["experiment=solve", "alpha_bias=0.5", "bias_after=100"],
    "solve_flat": ["experiment=solve", "mode=flat", "flat_reward=task"],
}
SIZES = {"seeds": 3, "steps": None, "eval_episodes": 1024}  # steps None: experiment=solve's total_steps
QUICK_SIZES = {"seeds": 2, "steps": 1280, "eval_episodes": 8}


def main(argv=None):
  p = ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--steps", type=integer(1), help="env steps per seed (default: experiment=solve's total_steps, "
                 f"--quick {QUICK_SIZES['steps']})")
  sweep_flags(p, "runs/solve_seeds", SIZES, QUICK_SIZES)
  p.add_argument("--only", nargs="+", choices=list(CELLS), help="run only these cells")
  p.add_argument("overrides", nargs="*", help="extra config overrides for every cell, e.g. env.held_start=0")
  args = p.parse_args(argv)
  fill_sizes(args, SIZES, QUICK_SIZES)
  check_seeds(args)
  check_out_folder(args.out)
  quick = QUICK + ["bias_after=20"] if args.quick else []  # the bias inside the quick 40-step episodes
  extra = quick + args.overrides + ([f"total_steps={args.steps}"] if args.steps is not None else [])
  cells = [(name, o) for name, o in CELLS.items() if not args.only or name in args.only]
  rows = run_cells(cells, extra, args.seeds, args.eval_episodes, args.out, first_seed=args.first_seed,
                   restart=args.restart)
  path = report_cells("solve", rows, args.out, not (args.quick or args.only), args.quick, steps=args.steps,
                      overrides=args.overrides, eval_episodes=args.eval_episodes)
  return rows, path


if __name__ == "__main__":
  main()
