"""Subprocess helpers and the tiny CLI config that the CLI and reliability tests share.

Every training subprocess uses TINY (only total_steps, run_dir, seed and lr vary, none of which
changes the compiled program), so after the first run the rest load it from the persistent cache.
"""

import csv
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TINY = ["tau=10", "envs=32", "env.episode_length=50", "algo.windows_per_iter=5", "lr=5e-4", "manager_lr=1e-3",
        "algo.worker_hidden=[64,64]", "algo.manager_hidden=[16]", "checkpoint_every=5"]
ITERS = 40  # iterations of the shared trained run
# TINY's worker rate is 5e-4. At 1e-3 the shared run was fragile: on an AMD EPYC (CI's CPU) seed 0 reached
# (0.27 -> 0.21 m) and then collapsed (PPO clip fraction 0.35, return 7 -> 1) and ended further away
# (0.50 m) than the random policy; on an Intel CPU it passed. At 5e-4 six seeds on the EPYC ended at
# 0.68-0.76 of the random policy's distance. Every TINY run uses the same rate, so runs of one seed
# agree row for row (test_reliability) and the notebooks' TINY is this one.
STEPS_PER_ITER = 32 * 5 * 10
# Tests of the research probes' GraspEnv runs (benchmarks/claw_probe.py, tf32_probe.py): each compiles programs
# that no other test shares, 1-3 minutes apiece on 2 cores with a cold cache (CI's case). The suite leaves them
# out to stay nearer 15 minutes there; their refusals and the emulation's unit test still run.
slow = pytest.mark.skipif(os.environ.get("HRL_MJX_TEST_SLOW") != "1",
                          reason="compiles GraspEnv programs no other test shares: HRL_MJX_TEST_SLOW=1 runs it")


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
