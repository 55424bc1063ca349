"""The benchmark scripts keep working: benchmarks/throughput.py in its tiny CPU size.

Its brax row is also our brax compatibility check: brax's own ppo.train trains GraspEnv unmodified.
"""

import json

from benchmarks import throughput


def test_throughput_quick_compares_all_trainers(tmp_path):
  out = tmp_path / "throughput.json"
  # The flat row is left out: the same function as the hierarchical one, and another compile on CPU.
  rows = throughput.main(["--quick", "--skip", "flat", "--out", str(out)])
  assert [r["trainer"] for r in rows] == ["raw env.step", "hierarchical", "brax ppo.train"]
  by = {r["trainer"]: r for r in rows}
  for r in rows:
    assert r["envs"] == 32 and r["steps_per_s"] > 0 and r["iter_s"] > 0
  for name in ("hierarchical",):
    assert by[name]["vs_raw"] == round(by[name]["steps_per_s"] / by["raw env.step"]["steps_per_s"], 3)
    assert by[name]["vs_brax"] == round(by[name]["steps_per_s"] / by["brax ppo.train"]["steps_per_s"], 3)
  assert by["raw env.step"]["vs_raw"] is None and by["brax ppo.train"]["vs_brax"] is None
  record = json.loads(out.read_text())
  assert record["benchmark"] == "throughput" and record["rows"] == rows and record["device"]


def test_sweep_metrics_csv_reads_like_a_training_run(tmp_path):
  """tau_sweep's per-seed metrics.csv has each column once, episodes counted so far (as hrl_mjx.train)."""
  import csv

  import numpy as np

  from benchmarks.tau_sweep import write_metrics_csv

  path = tmp_path / "metrics.csv"
  n = write_metrics_csv(str(path), {"episodes": np.array([0.0, 4.0, 4.0]), "success_rate": np.array([0.0, 0.5, 1.0])}, 100)
  with open(path) as f:
    header = next(csv.reader(f))
  with open(path) as f:
    rows = list(csv.DictReader(f))
  assert n == 3 and header == ["iteration", "env_steps", "episodes", "success_rate"]
  assert [float(r["episodes"]) for r in rows] == [0.0, 4.0, 8.0] and rows[-1]["env_steps"] == "300"
