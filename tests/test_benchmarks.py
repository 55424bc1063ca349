"""The benchmark scripts keep working: benchmarks/throughput.py in its tiny CPU size, and tau_sweep.py's (and
solve.py's) cells, chunks, merges and summaries on a toy env or stand-in commands.

throughput's brax row is also our brax compatibility check: brax's own ppo.train trains GraspEnv unmodified.
"""

import json
import os

import pytest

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
  assert by["hierarchical"]["repeat_max_diff"] == 0.0  # the same seed twice on CPU: bit for bit
  record = json.loads(out.read_text())
  assert record["benchmark"] == "throughput" and record["rows"] == rows and record["device"]


def test_throughput_quick_trains_the_tests_tiny_cli_config(tmp_path, monkeypatch):
  """--quick trains the CLI's TINY configs (tests/cli_utils.py) but for the run's length, so its init and iteration
  are the programs of the CLI tests' shared run (conftest's FILE_ORDER runs that first) and the suite compiles
  them once; a TINY or --quick change that parts them costs the suite minutes of compiling on 2 cores."""
  import dataclasses

  from cli_utils import TINY
  from hrl_mjx.train import build_configs, compose

  seen = []
  monkeypatch.setattr(throughput, "measure_ours", lambda env, cfg, iters: seen.append((env, cfg)) or
                      {"compile_s": 0.0, "iter_s": 1.0, "steps_per_s": 1.0, "repeat_max_diff": 0.0})
  throughput.main(["--quick", "--skip", "raw", "flat", "brax", "--out", str(tmp_path / "t.json")])
  train_cfg, env_cfg = build_configs(compose(TINY))
  (env, cfg), = seen
  assert env.config == env_cfg
  assert dataclasses.replace(cfg, total_steps=train_cfg.total_steps, checkpoint_every=train_cfg.checkpoint_every) == train_cfg


def test_max_difference_sees_one_changed_leaf():
  import jax
  import jax.numpy as jnp

  a = {"w": jnp.zeros(3), "key": jax.random.key(0), "n": jnp.int32(4)}
  assert throughput.max_difference(a, a) == 0.0
  assert throughput.max_difference(a, {**a, "w": jnp.array([0.0, 0.5, 0.0])}) == 0.5
  assert throughput.max_difference(a, {**a, "key": jax.random.key(1)}) > 0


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


def _fake_cells(log):
  """A run_cells command whose cells log their start and end, sleep, and print a row (exit 1 if named fail*)."""
  import sys

  def command(members):
    name = "+".join(n for n, _ in members)
    rows = [{"cell": n} for n, _ in members]
    code = (f"import json, sys, time; log = open({str(log)!r}, 'a'); log.write('start {name}\\n'); log.flush(); "
            f"time.sleep(0.4); log.write('end {name}\\n'); log.close(); "
            f"sys.exit(1) if {name!r}.startswith('fail') else print(json.dumps({rows!r}))")
    return [sys.executable, "-c", code]
  return command


def test_sweep_runs_cells_in_parallel_and_the_klimek_manager_after_its_skills(tmp_path):
  from benchmarks.tau_sweep import KLIMEK, run_cells

  log = tmp_path / "log"
  cells = [(n, KLIMEK.get(n, [])) for n in ("klimek", "exp1_tau5", "klimek_reacher", "klimek_gripper", "flat_task")]
  rows = run_cells(cells, [], 1, 1, str(tmp_path / "out"), parallel=2, command=_fake_cells(log))
  assert [r["cell"] for r in rows] == [n for n, _ in cells]  # the order asked for, not the order finished
  events = log.read_text().split("\n")[:-1]
  running, most = set(), 0
  for e in events:
    kind, name = e.split()
    running = running | {name} if kind == "start" else running - {name}
    most = max(most, len(running))
  assert most == 2  # two at once, never three
  assert events.index("start klimek") > max(events.index("end klimek_reacher"), events.index("end klimek_gripper"))
  assert (tmp_path / "out" / "logs" / "flat_task.out").read_text().strip() == '[{"cell": "flat_task"}]'


def test_sweep_relays_each_running_cells_latest_progress_line(tmp_path, monkeypatch, capsys):
  """A cell's progress bar (tqdm redraws it on stderr with \\r) reaches the console as its latest line,
  each new line once."""
  import sys

  from benchmarks import tau_sweep

  code = ("import sys, time; [(sys.stderr.write(f'\\rtrain {k}/3'), sys.stderr.flush(), time.sleep(0.5)) "
          "for k in range(1, 4)]; print('{\"cell\": \"a\"}')")
  monkeypatch.setattr(tau_sweep, "PROGRESS_S", 0.1)
  rows = tau_sweep.run_cells([("a", [])], [], 1, 1, str(tmp_path / "out"), command=lambda m: [sys.executable, "-c", code])
  relayed = [x for x in capsys.readouterr().out.splitlines() if x.startswith("  a: ")]
  assert rows == [{"cell": "a"}]
  ks = [int(x.split()[-1].split("/")[0]) for x in relayed]
  assert relayed == [f"  a: train {k}/3" for k in ks]  # the latest line alone, not the file's whole stderr
  assert len(ks) >= 2 and ks == sorted(set(ks))  # every update, 0.5 s apart, once and in order


def test_sweep_names_the_cells_that_failed_and_skips_what_waits_on_them(tmp_path):
  import pytest

  from benchmarks import tau_sweep

  log = tmp_path / "log"
  cells = [("klimek_reacher", []), ("flat_task", []), ("klimek", tau_sweep.KLIMEK["klimek"])]  # waits on a skill that fails
  command = _fake_cells(log)
  with pytest.raises(SystemExit, match="klimek_reacher, klimek did not finish"):
    tau_sweep.run_cells(cells, [], 1, 1, str(tmp_path / "out"), parallel=3,
                        command=lambda m: command([("fail_reacher", o) if n == "klimek_reacher" else (n, o) for n, o in m]))
  text = log.read_text()
  assert "end fail_reacher" in text and "end flat_task" in text and "start klimek" not in text


def test_a_cell_that_names_skill_cells_waits_for_all_of_them_and_gets_each_seeds_own_folders(tmp_path):
  """pick_place's klimek cell names three skill cells in a list (skill:CELL): it starts after all three have
  ended, and seed s's overrides name seed s's folder of each."""
  from benchmarks import pick_place, tau_sweep

  log, out = tmp_path / "log", tmp_path / "out"
  cells = [(n, pick_place.CELLS[n]) for n in ("klimek", "skill_reach", "skill_grasp", "skill_place", "flat_task")]
  rows = tau_sweep.run_cells(cells, [], 1, 1, str(out), parallel=3, command=_fake_cells(log))
  assert [r["cell"] for r in rows] == [n for n, _ in cells]
  events = log.read_text().split("\n")[:-1]
  assert events.index("start klimek") > max(events.index(f"end {s}") for s in pick_place.SKILL_CELLS)
  overrides = pick_place.CELLS["klimek"]
  assert tau_sweep.skill_refs(overrides) == list(pick_place.SKILL_CELLS)
  runs = [o for o in tau_sweep.with_skills(overrides, str(out), 3) if o.startswith("skill_runs=")]
  assert runs == ["skill_runs=[" + ",".join(str(out / s / "3") for s in pick_place.SKILL_CELLS) + "]"]


@pytest.mark.parametrize("script,argv,message", [
    ("tau_sweep", ["--parallel", "0"], "--parallel 0: allowed are integers >= 1"),
    ("tau_sweep", ["--seeds", "0"], "--seeds 0: allowed are integers >= 1"),
    ("solve", ["--first-seed", "-1"], "--first-seed -1: allowed are integers >= 0")])
def test_sweeps_refuse_bad_counts_before_running_anything(tmp_path, script, argv, message):
  import importlib

  main = importlib.import_module(f"benchmarks.{script}").main
  with pytest.raises(SystemExit, match=message):
    main([*argv, "--out", str(tmp_path / "out")])
  assert not (tmp_path / "out").exists()


def test_klimek_cell_checks_the_skills_of_its_own_first_seed(tmp_path, monkeypatch):
  """--first-seed 1 --only klimek: the config is built against the seed-1 skills, not seed 0's (absent)."""
  import hrl_mjx.train
  from benchmarks import tau_sweep

  seen = []

  def compose(overrides):
    seen.extend(overrides)
    raise RuntimeError("stop before building anything")

  monkeypatch.setattr(hrl_mjx.train, "compose", compose)
  with pytest.raises(RuntimeError, match="stop before"):
    tau_sweep.run_cell("klimek", tau_sweep.KLIMEK["klimek"], 2, 8, str(tmp_path), first_seed=1)
  assert f"reacher_run={tmp_path / 'klimek_reacher' / '1'}" in seen
  assert f"gripper_run={tmp_path / 'klimek_gripper' / '1'}" in seen


def _seed_folder(root, cell, seed, ret, train_returns, alpha_end=0.5):
  folder = root / cell / str(seed)
  (folder / "eval").mkdir(parents=True)
  summary = {"episode_return": ret, "success_rate": 0.0, "reached_rate": 0.1, "grasped_rate": 0.0,
             "lifted_rate": 0.0, "alpha_start": 0.9, "alpha_end": alpha_end, "final_hand_object_dist": 0.1}
  (folder / "eval" / "summary.json").write_text(json.dumps(summary))
  lines = ["iteration,episode_return"] + [f"{i},{r}" for i, r in enumerate(train_returns)]
  (folder / "metrics.csv").write_text("\n".join(lines) + "\n")


def test_sweep_summary_pools_the_seeds_of_a_cell_across_sweeps(tmp_path):
  """--summarize: seeds of one cell from two sweeps' folders make one row; the training return is the mean
  of the finished episodes' returns in the last quarter of the run (NaN rows skipped; the last finished
  one where that quarter has none); a seed present twice is refused."""
  from benchmarks import tau_sweep

  a, b = tmp_path / "a", tmp_path / "b"
  _seed_folder(a, "exp1_tau10", 0, 100.0, [0.0] * 5 + [10.0] * 7 + ["nan"] * 4, alpha_end=0.2)
  _seed_folder(b, "exp1_tau10", 1, 110.0, ["nan"] + [20.0] * 10 + ["nan"], alpha_end=0.4)
  _seed_folder(b, "flat_task", 1, 50.0, [5.0])
  (b / "flat_task" / "1" / "config.yaml").write_text("mode: flat\nflat_reward: task\n")
  (b / "exp1_tau10" / "logs").mkdir()  # not a seed folder
  rows, path = tau_sweep.main(["--summarize", str(a), str(b), "--out", str(tmp_path / "sum")])
  by = {r["cell"]: r for r in rows}
  assert set(by) == {"exp1_tau10", "flat_task"} and by["exp1_tau10"]["seeds"] == "0 1"
  assert by["exp1_tau10"]["episode_return"] == 105.0 and by["exp1_tau10"]["episode_return_sd"] == 5.0
  assert by["exp1_tau10"]["alpha_end"] == 0.3 and by["exp1_tau10"]["train_return"] == 15.0
  assert by["flat_task"]["seeds"] == "1" and by["flat_task"]["train_return_sd"] == 0.0
  assert tau_sweep.readable(by["exp1_tau10"])["reached"] == "10.0 +- 0.0"
  assert by["flat_task"]["alpha_start"] is None and tau_sweep.readable(by["flat_task"])["alpha end"] == "-"
  assert json.loads(open(path).read())["rows"] == rows
  _seed_folder(tmp_path / "c", "flat_task", 1, 60.0, [5.0])
  with pytest.raises(SystemExit, match="seed 1 of flat_task is in .* and "):
    tau_sweep.main(["--summarize", str(b), str(tmp_path / "c"), "--out", str(tmp_path / "sum2")])
  with pytest.raises(SystemExit, match="is not a folder"):
    tau_sweep.main(["--summarize", str(tmp_path / "missing"), "--out", str(tmp_path / "sum3")])


def test_cpu_model_names_the_first_processor_its_family_and_vector_isa(tmp_path):
  """A masked model name ("AMD EPYC") is not enough to say which CPU trained a run: the family, model and
  widest vector ISA are added; the first processor's block only; no cpuinfo gives ''."""
  from benchmarks import common

  info = tmp_path / "cpuinfo"
  info.write_text("processor\t: 0\ncpu family\t: 26\nmodel\t\t: 2\nmodel name\t: AMD EPYC\n"
                  "flags\t\t: fpu sse2 avx avx2 avx512f\n\n"
                  "processor\t: 1\ncpu family\t: 25\nmodel\t\t: 1\nmodel name\t: Other\nflags\t\t: avx\n")
  assert common.cpu_model(str(info)) == "AMD EPYC, family 26 model 2, avx512f"
  info.write_text("processor\t: 0\nmodel name\t: Intel(R) Xeon(R)\nflags\t\t: fpu avx avx2\n")
  assert common.cpu_model(str(info)) == "Intel(R) Xeon(R), avx2"
  assert common.cpu_model(str(tmp_path / "missing")) == ""


@pytest.mark.parametrize("total,chunk,sizes", [
    (10, None, [10]), (10, 20, [10]), (10, 5, [5, 5]), (12, 5, [4, 4, 4]), (11, 4, [4, 4, 3]), (7, 1, [1] * 7)])
def test_chunk_sizes_cover_the_run_with_one_program_where_they_can(total, chunk, sizes):
  from benchmarks.tau_sweep import chunk_sizes

  assert chunk_sizes(total, chunk) == sizes


def test_a_sweep_cell_cut_between_chunks_continues_to_the_state_of_an_uncut_run(tmp_path, monkeypatch):
  """train_in_chunks: a run given no chunk (scans of progress_chunk iterations, each ticking on_chunk), and the
  same run in chunks of 1 iteration (progress_chunk's own size: one program for both) cut after its second chunk
  and started again from its folder, end in the same state with the same metrics; the learning rate (linear to 0)
  counts the whole run's updates in every chunk. (The config of the next test: one chunk program for both.)"""
  import jax
  import numpy as np

  import hrl_mjx.checkpoint
  from benchmarks.tau_sweep import train_in_chunks
  from hrl_mjx.config import TrainConfig
  from hrl_mjx.trainer import make_trainer
  from toy_env import CountingEnv

  cfg = TrainConfig(tau=5, envs=2, episode_length=20, windows_per_iter=2, num_minibatches=1, total_steps=140,
                    mode="hierarchical", worker_hidden=(8,), manager_hidden=(8,), lr_schedule="linear")
  trainer = make_trainer(CountingEnv([7.0, 0.0]), cfg)
  assert cfg.num_iterations == 7
  states = jax.vmap(trainer.init)(jax.random.split(jax.random.PRNGKey(0), 2))
  ticks = []
  whole, whole_m, *_, first = train_in_chunks(trainer, states, on_chunk=ticks.append)
  assert first == 0 and ticks == [1] * 7  # 7 iterations: the largest divisor up to 7 / PROGRESS_CHUNKS, at least 1

  class Cut(Exception):
    pass

  saved, real_save = [], hrl_mjx.checkpoint.Checkpointer.save

  def save_then_cut(self, step, state, metrics=None):
    real_save(self, step, state, metrics)
    saved.append(step)
    if len(saved) == 2:
      raise Cut

  partial = str(tmp_path / "partial")
  monkeypatch.setattr(hrl_mjx.checkpoint.Checkpointer, "save", save_then_cut)
  with pytest.raises(Cut):
    train_in_chunks(trainer, states, 1, partial)
  monkeypatch.setattr(hrl_mjx.checkpoint.Checkpointer, "save", real_save)
  started = []
  cut, cut_m, _, train_s, first = train_in_chunks(trainer, states, 1, partial, on_compiled=started.append)
  assert saved == [1, 2] and first == 2 and started == [2] and train_s > 0
  same = jax.tree.map(lambda a, b: np.array_equal(np.asarray(a), np.asarray(b)), whole, cut)
  assert all(jax.tree.leaves(same)) and np.asarray(cut.iteration).tolist() == [7, 7]
  assert set(cut_m) == set(whole_m) and all(cut_m[k].shape == (2, 7) for k in cut_m)
  for k in whole_m:
    np.testing.assert_array_equal(cut_m[k], whole_m[k], err_msg=k)
  # A folder whose last chunk was kept trains nothing more.
  again, again_m, compile_s, train_s, first = train_in_chunks(trainer, states, 1, partial)
  assert first == 7 and compile_s == train_s == 0.0 and int(again.iteration[0]) == 7
  np.testing.assert_array_equal(again_m["episode_return"], whole_m["episode_return"])


def test_a_sweep_cell_whose_chunks_do_not_divide_it_compiles_one_program(monkeypatch):
  """7 iterations in chunks of at most 4 (7 is prime: 4, then 3): one compiled program runs both (the last chunk
  passes the state through its 4th step), and the run ends as the same run in 7 chunks of 1, metrics and all."""
  import jax
  import numpy as np

  from benchmarks import tau_sweep
  from hrl_mjx.config import TrainConfig
  from hrl_mjx.trainer import make_trainer
  from toy_env import CountingEnv

  cfg = TrainConfig(tau=5, envs=2, episode_length=20, windows_per_iter=2, num_minibatches=1, total_steps=140,
                    mode="hierarchical", worker_hidden=(8,), manager_hidden=(8,), lr_schedule="linear")
  trainer = make_trainer(CountingEnv([7.0, 0.0]), cfg)
  assert cfg.num_iterations == 7 and tau_sweep.chunk_sizes(7, 4) == [4, 3]
  states = jax.vmap(trainer.init)(jax.random.split(jax.random.PRNGKey(1), 2))
  lengths, real = [], tau_sweep.chunk_program
  monkeypatch.setattr(tau_sweep, "chunk_program", lambda t, n: lengths.append(n) or real(t, n))
  four, four_m, *_ = tau_sweep.train_in_chunks(trainer, states, 4)
  ones, ones_m, *_ = tau_sweep.train_in_chunks(trainer, states, 1)
  assert lengths == [4, 1]  # one program a run
  assert np.asarray(four.iteration).tolist() == [7, 7]
  assert throughput.max_difference(four, ones) == 0.0  # params, optimisers, normaliser, envs, RNG: bit for bit
  assert set(four_m) == set(ones_m) and all(four_m[k].shape == (2, 7) for k in four_m)
  for k in ones_m:
    np.testing.assert_array_equal(four_m[k], ones_m[k], err_msg=k)


@pytest.mark.parametrize("total, chunk", [(489, 3), (480, 24), (6, 1), (41, 1), (40, 2)])
def test_progress_chunk_divides_the_run_into_about_twenty_scans(total, chunk):
  from benchmarks.tau_sweep import progress_chunk

  assert progress_chunk(total) == chunk


def test_a_sweep_scan_has_no_host_callback_so_the_persistent_cache_keeps_it():
  """JAX writes no persistent cache entry for a program with a host callback (jax.debug.callback): the scan
  that train_in_chunks compiles has none, the same scan ticking per iteration (train_from's on_iteration) has."""
  import functools

  import jax

  from benchmarks.tau_sweep import chunk_program
  from hrl_mjx.config import TrainConfig
  from hrl_mjx.trainer import make_trainer
  from toy_env import CountingEnv

  cfg = TrainConfig(tau=5, envs=2, episode_length=20, windows_per_iter=2, num_minibatches=1, total_steps=40,
                    mode="hierarchical", worker_hidden=(8,), manager_hidden=(8,))
  trainer = make_trainer(CountingEnv([7.0, 0.0]), cfg)
  states = jax.vmap(trainer.init)(jax.random.split(jax.random.PRNGKey(0), 2))
  ticking = jax.jit(jax.vmap(functools.partial(trainer.train_from, on_iteration=print, iterations=2)))
  assert "callback" in ticking.lower(states).as_text()
  assert "callback" not in chunk_program(trainer, 2).lower(states, 2).as_text()


def test_a_sweep_run_again_keeps_its_finished_cells_and_refuses_other_settings(tmp_path, capsys):
  """run_cells with an --out of an earlier, cut run: finished cells (cell.json) are kept, not run again;
  a cell folder with other settings, or one without settings.json, stops the sweep before anything runs."""
  from benchmarks import tau_sweep

  out, log = tmp_path / "out", tmp_path / "log"
  cells = [("exp1_tau5", ["tau=5"]), ("exp1_tau10", ["tau=10"])]
  tau_sweep.run_cells(cells[:1], ["total_steps=9"], 1, 1, str(out), command=_fake_cells(log))
  (out / "exp1_tau5" / "cell.json").write_text(json.dumps({"cell": "exp1_tau5", "kept": True}))
  rows = tau_sweep.run_cells(cells, ["total_steps=9"], 1, 1, str(out), command=_fake_cells(log))
  assert rows == [{"cell": "exp1_tau5", "kept": True}, {"cell": "exp1_tau10"}]
  assert log.read_text().split() == ["start", "exp1_tau5", "end", "exp1_tau5", "start", "exp1_tau10", "end", "exp1_tau10"]
  assert "kept exp1_tau5" in capsys.readouterr().out
  with pytest.raises(SystemExit, match=r"exp1_tau5 holds cell exp1_tau5 with seeds=1, not 2: pass the same settings"):
    tau_sweep.run_cells(cells, ["total_steps=9"], 2, 1, str(out), command=_fake_cells(log))
  (tmp_path / "old" / "exp1_tau5").mkdir(parents=True)
  (tmp_path / "old" / "exp1_tau5" / "cell.json").write_text("{}")
  with pytest.raises(SystemExit, match="without settings.json"):
    tau_sweep.run_cells(cells, [], 1, 1, str(tmp_path / "old"), command=_fake_cells(log))
  assert log.read_text().count("start") == 2 and (tmp_path / "old" / "exp1_tau5" / "cell.json").read_text() == "{}"


def test_rollout_gives_every_cell_the_same_rollout_length():
  """--rollout 80: windows_per_iter = 80 / tau for each cell, the Klimek cells' tau (8) read from their config;
  a rollout that some tau does not divide, or one set twice, is refused with one line."""
  from benchmarks import tau_sweep

  cells = [("exp1_tau5", ["experiment=paper_exp1", "tau=5"]), ("exp2_tau20", ["experiment=paper_exp2", "tau=20"]),
           ("klimek_reacher", ["experiment=klimek_reacher"])]
  got = dict(tau_sweep.with_rollout(cells, 80, []))
  assert got["exp1_tau5"] == ["experiment=paper_exp1", "tau=5", "algo.windows_per_iter=16"]
  assert got["exp2_tau20"][-1] == "algo.windows_per_iter=4" and got["klimek_reacher"][-1] == "algo.windows_per_iter=10"
  with pytest.raises(SystemExit, match=r"--rollout 50 is not a multiple of cell exp2_tau20's tau \(20\): allowed are multiples of 40"):
    tau_sweep.with_rollout(cells, 50, [])
  with pytest.raises(SystemExit, match="--rollout and algo.windows_per_iter both set"):
    tau_sweep.with_rollout(cells, 80, ["algo.windows_per_iter=2"])


def test_exp1_and_exp2_in_one_vmapped_program_train_as_in_their_own(tmp_path):
  """--merge-bias's premise: the bias is data of the state, so a biased run (alpha_bias 0.5, from step 6) stacked
  beside a plain one under the plain run's trainer ends where it ends under its own trainer, and the two differ
  (the bias reaches the training). Equal to float rounding, not bit for bit: a batch of two runs rounds its
  matrix products otherwise than one run alone (seen: 1e-7 in the state, 1.4e-6 in the metrics)."""
  import dataclasses

  import jax
  import numpy as np

  from benchmarks.tau_sweep import program_difference, with_bias
  from hrl_mjx.config import TrainConfig
  from hrl_mjx.tasks.grasp.env import default_config
  from hrl_mjx.trainer import make_trainer
  from toy_env import CountingEnv

  plain = TrainConfig(tau=5, envs=2, episode_length=20, windows_per_iter=2, num_minibatches=1, total_steps=80,
                      mode="hierarchical", worker_hidden=(8,), manager_hidden=(8,), manager_reward="blended")
  biased = dataclasses.replace(plain, alpha_bias=0.5, bias_after=6)
  env = CountingEnv([7.0, 0.0])
  scene = default_config()
  assert program_difference((plain, scene), (biased, scene)) is None
  assert program_difference((plain, scene), (dataclasses.replace(biased, tau=10), scene)) == "tau"
  assert program_difference((plain, scene), (biased, dataclasses.replace(scene, c1=-2.0))) == "env.c1"
  # Each run under its own trainer (init outside jit holds the bias as data: both train_from are one program).
  own = [jax.jit(t.train_from)(t.init(jax.random.PRNGKey(3))) for t in (make_trainer(env, c) for c in (plain, biased))]
  trainer = make_trainer(env, plain)
  init = trainer.init(jax.random.PRNGKey(3))
  states = jax.tree.map(lambda *x: jax.numpy.stack(x), with_bias(init, plain), with_bias(init, biased))
  merged, merged_m = jax.jit(jax.vmap(trainer.train_from))(states)
  close = lambda a, b, msg: np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-5, err_msg=msg)  # noqa: E731
  for j, (state, metrics) in enumerate(own):
    for (path, a), b in zip(jax.tree_util.tree_flatten_with_path(merged)[0], jax.tree.leaves(state)):
      if np.issubdtype(np.asarray(b).dtype, np.number):
        close(np.asarray(a)[j], np.asarray(b), f"{j} {jax.tree_util.keystr(path)}")
    for k in metrics:
      close(np.asarray(merged_m[k])[j], np.asarray(metrics[k]), f"{j} {k}")
  assert not np.array_equal(np.asarray(own[0][1]["alpha_mean"]), np.asarray(own[1][1]["alpha_mean"]))


def test_merge_bias_pairs_exp1_and_exp2_of_a_tau_in_one_process(tmp_path):
  """run_cells(merge=True): exp1_tauT and exp2_tauT start as one process (one log), each gets its row and
  a settings.json that names its partner; the same --out without the merge is refused before anything runs,
  and a group whose members would compile to different programs stops in one line."""
  from benchmarks import tau_sweep

  cells = [(f"{e}_tau{t}", [f"tau={t}"]) for t in (5, 10) for e in ("exp1", "exp2")] + [("flat_task", [])]
  assert [[n for n, _ in g] for g in tau_sweep.merged_groups(cells, True)] == [
      ["exp1_tau5", "exp2_tau5"], ["exp1_tau10", "exp2_tau10"], ["flat_task"]]
  assert [len(g) for g in tau_sweep.merged_groups(cells[1:], True)] == [1, 2, 1]  # exp2_tau5 has no partner
  log, out = tmp_path / "log", tmp_path / "out"
  rows = tau_sweep.run_cells(cells, [], 1, 1, str(out), parallel=3, command=_fake_cells(log), merge=True)
  assert [r["cell"] for r in rows] == [n for n, _ in cells]
  assert sorted(x for x in log.read_text().split() if x not in ("start", "end")) == sorted(
      ["exp1_tau5+exp2_tau5", "exp1_tau10+exp2_tau10", "flat_task"] * 2)
  assert sorted(os.listdir(out / "logs")) == sorted(f"{n}.{x}" for n in ("exp1_tau5+exp2_tau5", "exp1_tau10+exp2_tau10",
                                                                           "flat_task") for x in ("out", "err"))
  settings = json.loads((out / "exp2_tau10" / "settings.json").read_text())
  assert settings["merged_with"] == ["exp1_tau10"]
  assert "merged_with" not in json.loads((out / "flat_task" / "settings.json").read_text())
  with pytest.raises(SystemExit, match=r"exp1_tau5 holds cell exp1_tau5 with merged_with=\['exp2_tau5'\], not None"):
    tau_sweep.run_cells(cells, [], 1, 1, str(out), command=_fake_cells(log))
  with pytest.raises(SystemExit, match=r"cells exp1_tau5 and exp2_tau10 cannot train as one program: they differ in tau"):
    tau_sweep.run_group([("exp1_tau5", ["experiment=paper_exp1", "tau=5"]), ("exp2_tau10", ["experiment=paper_exp2", "tau=10"])],
                        1, 1, str(tmp_path / "o2"))
