"""The table of experiment=pick_place over several seeds against its baselines, at one budget.

    python3 benchmarks/pick_place.py --seeds 4 --parallel 3 --out runs/pick_place     # GPU: the whole table
    python3 benchmarks/pick_place.py --seeds 4 --only klimek --out runs/pick_place    # the skills, then Klimek
    python benchmarks/pick_place.py --quick --out /tmp/pick_place_quick               # CPU smoke: tiny sizes

Cells, all at the preset's env, budget (--steps per seed), network sizes and PPO settings:
  hierarchical  experiment=pick_place: the manager's weights over reach, grasp, place (Dirichlet), eq. 17
  flat_task     flat PPO on the task reward (no manager, no eq. 17)
  flat_equal    flat PPO on the fixed equal blend (1/3 of each sub-task's reward)
  skill_reach, skill_grasp, skill_place
                Klimek et al.'s three skills: flat PPO on one sub-task's reward alone, from the states that
                sub-task meets (reach: home starts; grasp: near the box or holding it; place: holding it)
  klimek        a manager that picks one of the three frozen skills every tau steps, on the task reward
The budget is env steps per seed: each skill and the Klimek manager train a quarter of it, so that the
klimek row has seen as many env steps as the others. As in
tau_sweep.py, the seeds of a cell train at once in one vmapped computation, each cell in a fresh process
(--parallel at once share the card); each seed is a run folder OUT/<cell>/<seed>, evaluated on
--eval-episodes deterministic episodes from home starts; `python -m hrl_mjx.plots OUT/hierarchical` draws the
three weights. The summary goes to OUT/summary.json and, for all cells (no --quick, no --only), to
benchmarks/results/pick_place_<platform>.json.
"""

from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
from common import ArgumentParser, check_out_folder, fill_sizes, integer  # noqa: E402
from tau_sweep import cell_config, check_seeds, report_cells, run_cells, sweep_flags  # noqa: E402

PRESET = ["experiment=pick_place"]
FLAT_ON = ["mode=flat", "flat_reward=blended"]  # eq. 17 with fixed weights, or one sub-task's (flat_subtask)
CELLS = {
    "hierarchical": PRESET,
    "flat_task": PRESET + ["mode=flat"],
    "flat_equal": PRESET + FLAT_ON,
    "skill_reach": PRESET + FLAT_ON + ["flat_subtask=reach", "env.held_start=0.0"],
    "skill_grasp": PRESET + FLAT_ON + ["flat_subtask=grasp", "env.near_start=0.75"],
    "skill_place": PRESET + FLAT_ON + ["flat_subtask=place", "env.held_start=1.0"],
    "klimek": PRESET + ["manager_action=choice", "skill_runs=[skill:skill_reach,skill:skill_grasp,skill:skill_place]"],
}
SKILL_CELLS = ("skill_reach", "skill_grasp", "skill_place")
KLIMEK_CELLS, KLIMEK_PARTS = SKILL_CELLS + ("klimek",), 4  # three skills and the manager share the budget
# CPU smoke sizes: 8 envs, 50-step episodes, small networks (the sub-tasks, target and success as the preset's).
QUICK = ["envs=8", "env.episode_length=50", "algo.windows_per_iter=1", "algo.worker_hidden=[32,32]",
         "algo.manager_hidden=[16]", "algo.num_minibatches=2", "checkpoint_every=1000"]


SIZES = {"seeds": 4, "steps": None, "eval_episodes": 1024}  # steps None: the preset's total_steps
QUICK_SIZES = {"seeds": 2, "steps": 1600, "eval_episodes": 4}


def main(argv=None):
  p = ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--steps", type=integer(KLIMEK_PARTS), help="env steps per seed, at least 4 (a quarter each for the "
                 f"skills and the Klimek manager; default: the preset's total_steps, --quick {QUICK_SIZES['steps']})")
  sweep_flags(p, "runs/pick_place", SIZES, QUICK_SIZES)
  p.add_argument("--parallel", type=integer(1), default=1, help="cells run at once, each in its own process (GPU: they share the card)")
  p.add_argument("--only", nargs="+", choices=list(CELLS), help="run only these cells (klimek brings its skills)")
  p.add_argument("overrides", nargs="*", help="extra config overrides for every cell, e.g. envs=512")
  args = p.parse_args(argv)
  fill_sizes(args, SIZES, QUICK_SIZES)
  check_seeds(args)
  check_out_folder(args.out)
  extra = (QUICK if args.quick else []) + args.overrides
  if args.steps is None:
    args.steps = int(cell_config("hierarchical", PRESET + extra, build=False).total_steps)
  only = set(args.only or CELLS) | (set(SKILL_CELLS) if args.only and "klimek" in args.only else set())
  share = {name: args.steps // KLIMEK_PARTS if name in KLIMEK_CELLS else args.steps for name in CELLS}
  cells = [(name, o + [f"total_steps={share[name]}"]) for name, o in CELLS.items() if name in only]
  rows = run_cells(cells, extra, args.seeds, args.eval_episodes, args.out, args.parallel, args.first_seed,
                   restart=args.restart)
  path = report_cells("pick_place", rows, args.out, not (args.quick or args.only), args.quick, steps=args.steps,
                      overrides=args.overrides, eval_episodes=args.eval_episodes, parallel=args.parallel)
  return rows, path


if __name__ == "__main__":
  main()
