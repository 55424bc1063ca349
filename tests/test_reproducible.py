"""Same seed, same numbers: metrics rows pinned to the values this code gave before its library layers.

The pins were measured on CPU (float32) with the CLI; a change to what a run computes moves them. The
paper's hierarchy is the shared TINY run of the default config (tests/conftest.py `trained`);
experiment=solve runs at a CPU size through the in-memory API, which must agree with the CLI.
"""

import math
import os

import pytest

from cli_utils import read_csv

RTOL = 1e-5  # float32 on another CPU may round differently; any change to the computation moves more

PAPER = {  # TINY (tests/cli_utils.py), seed 0, iterations 1-3
    1: {"episode_return": 6.19328, "alpha_mean": 0.508552, "hand_object_dist": 0.2726843,
        "worker_policy_loss": -0.01029718, "worker_value_loss": 11.63167, "manager_value_loss": 6.439618},
    2: {"episode_return": 5.988577, "alpha_mean": 0.4922957, "hand_object_dist": 0.2744483,
        "worker_policy_loss": -0.007092852, "worker_value_loss": 12.4769, "manager_value_loss": 5.557017},
    3: {"episode_return": 6.20507, "alpha_mean": 0.5059169, "hand_object_dist": 0.2286884,
        "worker_policy_loss": -0.005822861, "worker_value_loss": 7.208364, "manager_value_loss": 6.259233},
}
SOLVE_OVERRIDES = ["experiment=solve", "envs=8", "env.episode_length=40", "algo.num_minibatches=4", "total_steps=320"]
SOLVE = {  # seed 0, iterations 1-2
    1: {"alpha_mean": 0.4438261, "hand_object_dist": 0.1234317, "worker_policy_loss": -0.04235958,
        "worker_value_loss": 3.191242, "manager_value_loss": 26.27607, "worker_entropy": 1.676523},
    2: {"episode_return": 12.8435, "alpha_mean": 0.4846537, "hand_object_dist": 0.1333536,
        "worker_policy_loss": -0.01424543, "worker_value_loss": 1.685774, "manager_value_loss": 13.78114,
        "worker_entropy": 1.677669},
}


def check(rows, pins):
  by_iteration = {int(float(r["iteration"])): r for r in rows}
  for it, values in pins.items():
    for key, value in values.items():
      got = float(by_iteration[it][key])
      assert math.isclose(got, value, rel_tol=RTOL), f"iteration {it} {key}: {got} != {value}"


def test_the_paper_hierarchy_gives_the_pinned_rows(trained):
  check(read_csv(os.path.join(trained, "metrics.csv")), PAPER)


@pytest.fixture(scope="module")
def solve_rows():
  from hrl_mjx import tasks, trainer
  from hrl_mjx.cli import build_configs, compose

  train_cfg, env_cfg = build_configs(compose(SOLVE_OVERRIDES))
  seen = []
  _, params, rows = trainer.train(tasks.load("grasp", env_cfg), train_cfg, lambda step, row: seen.append(step))
  return rows, seen, params


def test_solve_gives_the_pinned_rows_in_memory(solve_rows):
  rows, seen, _ = solve_rows
  check(rows, SOLVE)
  assert seen == [160, 320] and [r["env_steps"] for r in rows] == seen  # progress_fn: every logged row
  assert all(f"subtask_{k}" in rows[0] for k in ("reacher", "gripper"))  # the sub-task rewards logged by name
