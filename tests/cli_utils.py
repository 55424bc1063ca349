"""Subprocess helpers and the tiny CLI config that the CLI and reliability tests share.

Every training subprocess uses TINY (only total_steps, run_dir, seed and lr vary, none of which
changes the compiled program), so after the first run the rest load it from the persistent cache.
"""

import csv
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TINY = ["tau=10", "envs=32", "env.episode_length=50", "algo.windows_per_iter=5", "lr=5e-4", "manager_lr=1e-3",
        "algo.worker_hidden=[64,64]", "algo.manager_hidden=[16]", "checkpoint_every=5"]
ITERS = 40  # iterations of the shared trained run
# The worker's rate is 5e-4: at 1e-3 seed 0 of the shared run collapses on an AMD EPYC (CI's CPU; PPO clip fraction
# 0.35, return 7 -> 1) and ends farther from the box than the random policy, while at 5e-4 six seeds there end at
# 0.68-0.76 of the random policy's distance. Every TINY run uses the same rate, so runs of one seed agree row for
# row (test_reliability) and the notebooks' TINY is this one.
STEPS_PER_ITER = 32 * 5 * 10


def cli(module, *args, check=True):
  proc = subprocess.run([sys.executable, "-m", module, *args], cwd=ROOT, capture_output=True, text=True, timeout=600)
  if check and proc.returncode != 0:
    raise AssertionError(f"{module} {' '.join(args)} exited {proc.returncode}:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
  return proc


def train(run_dir, iters, *extra, check=True):
  return cli("hrl_mjx.train", *TINY, f"total_steps={iters * STEPS_PER_ITER}", f"run_dir={run_dir}", *extra, check=check)


def read_csv(path):
  with open(path) as f:
    return list(csv.DictReader(f))


# Damage done to a checkpoint folder (an orbax step) in the hostile-input tests.
def truncate_files(folder):
  """Every file but _METADATA cut to a third of its size."""
  for root, _, files in os.walk(folder):
    for name in files:
      if name != "_METADATA":
        os.truncate(os.path.join(root, name), max(os.path.getsize(os.path.join(root, name)) // 3, 1))


def delete_arrays(folder):
  """The array files (orbax's d/ folders) deleted."""
  for root, _, files in os.walk(folder):
    if os.path.basename(root) == "d":
      for name in files:
        os.remove(os.path.join(root, name))
