"""benchmarks/time_to_solve.py's loop on stand-ins (nothing compiles): evaluations outside the clock, the first
evaluation at the target per seed, the early stop once every seed is there."""

import time

import pytest


def _stand_ins(curve, train_s=0.05, eval_s=0.2):
  """train(state, n) sleeps train_s and counts iterations; evaluate(state) sleeps eval_s and reads success per
  seed from curve[iterations done]."""
  def train(state, n):
    time.sleep(train_s)
    return state + n

  def evaluate(state):
    time.sleep(eval_s)
    return curve[state]

  return train, evaluate


def test_the_clock_counts_training_alone_and_stops_once_every_seed_is_there():
  from benchmarks.time_to_solve import first_reached, train_until

  curve = {2: [0.5, 0.96], 4: [0.95, 0.97], 6: [1.0, 1.0], 8: [1.0, 1.0]}
  train, evaluate = _stand_ins(curve)
  state, history, eval_s = train_until(train, evaluate, 0, [2, 2, 2, 2], target=0.95)
  assert state == 4 and [h["iterations"] for h in history] == [2, 4]  # seed 0 gets there at 4: no chunk after
  assert 2 * 0.05 <= history[-1]["train_s"] < 2 * 0.05 + 0.15  # two evaluations of 0.2 s are not in it
  assert eval_s >= 2 * 0.2
  assert first_reached(history, 0, 0.95)["iterations"] == 4 and first_reached(history, 1, 0.95)["iterations"] == 2
  assert first_reached(history, 0, 0.99) is None


def test_full_trains_the_whole_budget():
  from benchmarks.time_to_solve import train_until

  train, evaluate = _stand_ins({2: [1.0], 4: [1.0], 5: [1.0]}, train_s=0.0, eval_s=0.0)
  state, history, _ = train_until(train, evaluate, 0, [2, 2, 1], target=0.5, full=True)
  assert state == 5 and len(history) == 3


@pytest.mark.parametrize("argv,message", [
    (["--seeds", "0"], "--seeds 0: allowed are integers >= 1"),
    (["--seeds", "abc"], "--seeds abc: allowed are integers >= 1"),
    (["--quick", "--final-episodes", "0"], "--final-episodes 0: allowed are integers in [1, 65536]"),
    (["--target", "1.5"], "--target 1.5: allowed is a number in (0, 1]"),
    (["tau=0"], "tau=0 is invalid"),
    (["total_steps=0"], "total_steps=0 is invalid: must be at least one iteration")])
def test_bad_input_is_one_line_before_anything_compiles(argv, message, tmp_path, capsys):
  from benchmarks import time_to_solve

  with pytest.raises(SystemExit) as e:
    time_to_solve.main([*argv, "--out", str(tmp_path / "out.json")])
  err = capsys.readouterr().err.strip().splitlines()
  assert e.value.code == 2 and len(err) == 1 and message in err[0]
  assert not (tmp_path / "out.json").exists()
