"""The benchmark scripts take hostile input well: a bad flag or override is one line, exit code 2, before a cell
starts, an env is built or a file is written; a sweep run again continues it, or starts over with --restart; no
cell outlives its sweep, kill -9 of the sweep included.

Nothing here compiles or trains: a script that gets past its checks fails the test (nothing_runs), and the sweeps'
cells are stand-in commands that sleep.
"""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from benchmarks import tau_sweep

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture
def nothing_runs(monkeypatch):
  """Fail the test where a script starts a cell, builds an env or measures anything: bad input stops before."""
  import hrl_mjx.tasks.grasp
  from benchmarks import compile_breakdown, env_throughput, levers, scaling, solve, throughput  # noqa: F401

  def ran(*args, **kwargs):
    pytest.fail("the script got past its input checks and ran something")

  # solve and pick_place import the sweep as the top-level module tau_sweep: a second copy.
  for sweep in (tau_sweep, sys.modules["tau_sweep"]):
    monkeypatch.setattr(sweep._Scheduler, "start", ran)
  for module, names in [(throughput, ("GraspEnv", "measure_ours", "measure_brax", "env_measure")),
                        (env_throughput, ("GraspEnv", "measure")),
                        (levers, ("GraspEnv", "measure", "scripted_success")),
                        (compile_breakdown, ("GraspEnv", "make_trainer")), (scaling, ("measure",)),
                        (hrl_mjx.tasks.grasp, ("GraspEnv",))]:
    for name in names:
      monkeypatch.setattr(module, name, ran)


def refused(capsys, script, argv):
  """The one stderr line of `script`.main(argv), which must exit with code 2 and print nothing else."""
  import importlib

  main = importlib.import_module(f"benchmarks.{script}").main
  with pytest.raises(SystemExit) as stop:
    main(argv)
  out, err = capsys.readouterr()
  assert stop.value.code == 2, err
  assert out == "" and len(err.splitlines()) == 1 and err.startswith("error: "), err
  return err.strip()


@pytest.mark.parametrize("script,argv,message", [
    ("tau_sweep", ["--seeds", "abc"], "--seeds abc: allowed are integers >= 1"),
    ("tau_sweep", ["--taus", "5", "0"], "--taus 0: allowed are integers >= 1"),
    ("tau_sweep", ["--taus", "5", "5"], "--taus 5 5: allowed are distinct integers"),
    ("tau_sweep", ["--chunk-steps", "0"], "--chunk-steps 0: allowed are integers >= 1"),
    ("tau_sweep", ["--eval-episodes", "100000"], "--eval-episodes 100000: allowed are integers in [1, 65536]"),
    ("tau_sweep", ["--first-seed", str(2**63 - 1), "--seeds", "2"], f"the last seed, {2**63}, is above 2**63 - 1"),
    ("tau_sweep", ["--bogus"], "unrecognized arguments: --bogus"),
    ("tau_sweep", ["--out", "{file}"], "a file: allowed is a folder"),
    ("solve", ["--only", "nope"], "--only invalid choice: 'nope'"),
    ("pick_place", ["--steps", "3"], "--steps 3: allowed are integers >= 4"),
    ("throughput", ["--envs", "64", "0"], "--envs 0: allowed are integers >= 1"),
    ("throughput", ["--tau", "7"], "--tau 7 is invalid: must be a divisor of --episode-length (500)"),
    ("throughput", ["--envs", "30"], "--envs 30: allowed with --minibatches 4 are its multiples"),
    ("throughput", ["--out", "{tmp}"], "a folder: allowed is the path of a JSON file"),
    ("env_throughput", ["--steps", "0"], "--steps 0: allowed are integers >= 1"),
    ("levers", ["--grasp-envs", "-1"], "--grasp-envs -1: allowed are integers >= 1"),
    ("scaling", ["--iters", "0"], "--iters 0: allowed are integers >= 1"),
    ("scaling", ["--devices", "99"], "--devices 99: allowed are device counts up to"),
    ("scaling", ["--quick", "--minibatches", "3"], "--minibatches 3 is invalid: must be a divisor of envs * --windows"),
    ("compile_breakdown", ["--tau", "7"], "--tau 7 is invalid: must be a divisor of episode_length (500)"),
    ("compile_breakdown", ["--envs", "0"], "--envs 0: allowed are integers >= 1")])
def test_a_bad_flag_is_one_line_exit_2_before_anything_runs(tmp_path, capsys, nothing_runs, script, argv, message):
  (tmp_path / "file").write_text("")
  argv = [a.format(tmp=tmp_path, file=tmp_path / "file") for a in argv]
  if "--out" not in argv:
    argv += ["--out", str(tmp_path / ("out" if script in ("tau_sweep", "solve", "pick_place") else "out.json"))]
  assert message in refused(capsys, script, argv)
  assert sorted(os.listdir(tmp_path)) == ["file"]


@pytest.mark.parametrize("script,argv,message", [
    ("tau_sweep", ["--quick", "tau=0"], "cell exp1_tau5: tau=0 is invalid: must be an integer > 0"),
    ("tau_sweep", ["--quick", "bogus_key=1"], "cell exp1_tau5: unknown key 'bogus_key': allowed keys are algo, "),
    ("tau_sweep", ["--quick", "algo.lrr=1"], "unknown key 'algo.lrr': allowed keys of algo are clip_eps, "),
    ("tau_sweep", ["--quick", "envs=abc"], "envs: Value 'abc' of type 'str' could not be converted to Integer"),
    ("tau_sweep", ["--taus", "5", "7"], "cell exp1_tau7: tau=7 is invalid: must be a divisor of episode_length"),
    ("tau_sweep", ["--quick", "--rollout", "30"], "--rollout 30 is not a multiple of cell klimek_reacher's tau (8)"),
    ("tau_sweep", ["--only", "klimek"], "cell klimek (seed 0) needs the runs of klimek_reacher, klimek_gripper"),
    ("solve", ["--quick", "bogus_key=1"], "cell solve: unknown key 'bogus_key'"),
    ("solve", ["total_steps=0"], "cell solve: total_steps=0 is invalid: must be an integer > 0"),
    ("pick_place", ["env.held_start=2"], "env.held_start=2.0 is invalid")])
def test_a_bad_override_refuses_the_whole_sweep_before_its_first_cell(tmp_path, capsys, nothing_runs, script, argv,
                                                                      message):
  """Every cell's config is built first (a bad value for a later cell too), so nothing starts and no settings.json
  is written that would block the corrected command."""
  assert message in refused(capsys, script, [*argv, "--out", str(tmp_path / "out")])
  assert not (tmp_path / "out").exists()


def test_quick_keeps_the_sizes_given_explicitly(tmp_path, monkeypatch):
  from benchmarks import solve, throughput

  class Stop(Exception):
    pass

  seen = {}

  def run_cells(cells, extra, seeds, eval_episodes, *args, **kwargs):
    seen.update(cells=[name for name, _ in cells], extra=extra, seeds=seeds, eval_episodes=eval_episodes)
    raise Stop

  monkeypatch.setattr(tau_sweep, "run_cells", run_cells)
  with pytest.raises(Stop):
    tau_sweep.main(["--quick", "--steps", "5", "--seeds", "1", "--taus", "10", "--eval-episodes", "3",
                    "--no-baselines", "--out", str(tmp_path / "out")])
  assert seen["cells"] == ["exp1_tau10", "exp2_tau10"] and (seen["seeds"], seen["eval_episodes"]) == (1, 3)
  assert "envs=16" in seen["extra"] and seen["extra"][-1] == "total_steps=5"  # the rest of --quick's sizes
  monkeypatch.setattr(solve, "run_cells", run_cells)
  with pytest.raises(Stop):
    solve.main(["--quick", "--seeds", "1", "--out", str(tmp_path / "out")])
  assert (seen["seeds"], seen["eval_episodes"], seen["extra"][-1]) == (1, 8, "total_steps=1280")
  cfgs = []
  monkeypatch.setattr(throughput, "measure_ours", lambda env, cfg, iters: cfgs.append((cfg, iters)) or
                      {"compile_s": 0.0, "iter_s": 1.0, "steps_per_s": 1.0, "repeat_max_diff": 0.0})
  throughput.main(["--quick", "--envs", "64", "--iters", "2", "--skip", "raw", "flat", "brax",
                   "--out", str(tmp_path / "t.json")])
  (cfg, iters), = cfgs
  assert (cfg.envs, iters, cfg.tau, cfg.episode_length) == (64, 2, 10, 50)


def _fake_cells(log):
  """A run_cells command whose cells log their start and print a row."""
  def command(members):
    rows = [{"cell": n} for n, _ in members]
    code = (f"import json; open({str(log)!r}, 'a').write('start {'+'.join(n for n, _ in members)}\\n'); "
            f"print(json.dumps({rows!r}))")
    return [sys.executable, "-c", code]
  return command


def test_a_changed_rerun_names_both_ways_and_restart_discards_the_earlier_cells(tmp_path, capsys):
  """A run with other settings is refused (one line naming continue and --restart); --restart trains the sweep's
  cells again and keeps the folder's other cells; a finished sweep (summary.json) is refused the same way."""
  out, log = tmp_path / "out", tmp_path / "log"
  cells = [("exp1_tau5", ["tau=5"]), ("exp1_tau10", ["tau=10"])]
  tau_sweep.run_cells(cells, ["total_steps=9"], 1, 1, str(out), command=_fake_cells(log))
  (out / "klimek_reacher").mkdir()  # an earlier sweep's cell that this one does not run
  capsys.readouterr()
  with pytest.raises(SystemExit) as stop:
    tau_sweep.run_cells(cells, ["total_steps=9"], 2, 1, str(out), command=_fake_cells(log))
  err = capsys.readouterr().err
  assert stop.value.code == 2 and len(err.splitlines()) == 1
  assert "exp1_tau5 holds cell exp1_tau5 with seeds=1, not 2: pass the same settings to continue it, --restart" in err
  rows = tau_sweep.run_cells(cells, ["total_steps=9"], 2, 1, str(out), command=_fake_cells(log), restart=True)
  assert rows == [{"cell": "exp1_tau5"}, {"cell": "exp1_tau10"}]
  assert log.read_text().split("\n")[:-1] == ["start exp1_tau5", "start exp1_tau10"] * 2
  assert json.loads((out / "exp1_tau10" / "settings.json").read_text())["seeds"] == 2
  assert (out / "klimek_reacher").is_dir()
  (out / "summary.json").write_text("{}")
  with pytest.raises(SystemExit, match=r"already holds a finished sweep \(summary.json\): pass --restart"):
    tau_sweep.run_cells(cells, ["total_steps=9"], 2, 1, str(out), command=_fake_cells(log))
  tau_sweep.run_cells(cells, ["total_steps=9"], 2, 1, str(out), command=_fake_cells(log), restart=True)
  assert not (out / "summary.json").exists() and log.read_text().count("start") == 6


def test_a_refused_cell_leaves_the_other_cells_folders_unwritten(tmp_path):
  """The second cell's folder holds other settings: the first cell gets no settings.json either."""
  out = tmp_path / "out"
  tau_sweep.run_cells([("exp1_tau10", ["tau=10"])], [], 1, 1, str(out), command=_fake_cells(tmp_path / "log"))
  with pytest.raises(SystemExit, match="exp1_tau10 holds cell exp1_tau10 with overrides"):
    tau_sweep.run_cells([("exp1_tau5", ["tau=5"]), ("exp1_tau10", ["tau=20"])], [], 1, 1, str(out),
                        command=_fake_cells(tmp_path / "log"))
  assert not (out / "exp1_tau5").exists()


def test_restart_with_bad_input_discards_nothing(tmp_path, capsys, nothing_runs):
  out = tmp_path / "out"
  (out / "exp1_tau5").mkdir(parents=True)
  for name in ("settings.json", "cell.json"):
    (out / "exp1_tau5" / name).write_text("{}")
  before = sorted(os.listdir(out / "exp1_tau5"))
  message = refused(capsys, "tau_sweep", ["--quick", "--only", "exp1_tau5", "--restart", "tau=0", "--out", str(out)])
  assert "tau=0 is invalid" in message
  assert sorted(os.listdir(out / "exp1_tau5")) == before and (out / "exp1_tau5" / "cell.json").read_text() == "{}"


# A sweep (the parent) of two stand-in cells that write their pid to PIDS and sleep; with NEST each cell starts a
# process of its own first (as XLA starts ptxas), which writes its pid too.
PARENT = """
import sys
sys.path.insert(0, {root!r})
from benchmarks import tau_sweep
pids, nest = sys.argv[1], sys.argv[2]
tau_sweep.run_cells([("a", []), ("b", [])], [], 1, 1, sys.argv[3], parallel=2,
                    command=lambda members: [sys.executable, {cell!r}, pids, nest])
"""
CELL = """
import os, subprocess, sys, time
if sys.argv[2] == "1":
  subprocess.Popen([sys.executable, "-c", "import os, sys, time; open(os.path.join(sys.argv[1], 'g%d' % os.getpid()), "
                    "'w').close(); time.sleep(120)", sys.argv[1]])
open(os.path.join(sys.argv[1], "c%d" % os.getpid()), "w").close()
time.sleep(120)
"""


def _ours(pid, pids):
  """Whether `pid` runs (a zombie has ended) and is a stand-in of this test (its command line names `pids`)."""
  try:
    with open(f"/proc/{pid}/stat") as f:
      state = f.read().rsplit(")", 1)[1].split()[0]
    with open(f"/proc/{pid}/cmdline", "rb") as f:
      return state != "Z" and str(pids).encode() in f.read()
  except OSError:
    return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the parent-death signal is Linux's")
@pytest.mark.parametrize("sig,nest", [(signal.SIGKILL, False), (signal.SIGTERM, True), (signal.SIGINT, True),
                                      (signal.SIGHUP, True)], ids=["SIGKILL", "SIGTERM", "SIGINT", "SIGHUP"])
def test_no_cell_outlives_its_sweep(tmp_path, sig, nest):
  """kill -9 of the sweep: its cells die with it (the parent-death signal); SIGTERM, Ctrl-C or a closed terminal:
  the sweep kills each cell's process group, what the cells started included."""
  pids = tmp_path / "pids"
  pids.mkdir()
  (tmp_path / "cell.py").write_text(CELL)
  (tmp_path / "parent.py").write_text(PARENT.format(root=ROOT, cell=str(tmp_path / "cell.py")))
  argv = [sys.executable, str(tmp_path / "parent.py"), str(pids), str(int(nest)), str(tmp_path / "out")]
  parent = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
  started = []
  try:
    deadline = time.time() + 60
    while len(os.listdir(pids)) < (4 if nest else 2):
      assert parent.poll() is None and time.time() < deadline, parent.communicate()
      time.sleep(0.1)
    started = [int(name[1:]) for name in os.listdir(pids)]
    parent.send_signal(sig)
    _, err = parent.communicate(timeout=30)
    deadline = time.time() + 5
    while any(_ours(p, pids) for p in started) and time.time() < deadline:
      time.sleep(0.1)
    assert [p for p in started if _ours(p, pids)] == []
    if sig != signal.SIGKILL:
      assert f"stopped by {sig.name}: the same command continues the sweep" in err
  finally:
    for p in started:
      if _ours(p, pids):
        os.kill(p, signal.SIGKILL)
    if parent.poll() is None:
      parent.kill()
      parent.wait()
