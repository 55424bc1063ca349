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
