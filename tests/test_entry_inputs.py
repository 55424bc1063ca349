"""Hostile input to evaluate, render and plots: one line `error: ...` naming the key, exit code 2 (a UsageError in
Python), and the disk as it was. Nothing here trains or compiles: run folders are written file by file, their
checkpoint a toy tree saved by orbax."""

import contextlib
import dataclasses
import logging
import os
import shutil
import subprocess
import sys
import typing

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from omegaconf import OmegaConf

from cli_utils import ROOT, delete_arrays, truncate_files
from hrl_mjx import evaluate, plots, render
import hrl_mjx.cli as app_cli
from hrl_mjx.cli import CONFIG_DIR, UsageError, check_command, compose


def tree(root) -> dict:
  """{path: (size, mtime)} of every file and folder under root, root included."""
  out = {".": (0, os.stat(root).st_mtime_ns)}
  for folder, dirs, files in os.walk(root):
    for name in dirs + files:
      path = os.path.join(folder, name)
      st_ = os.lstat(path)
      out[os.path.relpath(path, root)] = (0 if name in dirs else st_.st_size, st_.st_mtime_ns)
  return out


def write_run(path) -> str:
  """A run folder as evaluate and render read it: config.yaml as training saves it, metrics.csv, and latest and best
  checkpoints of a toy tree (the checkers read a checkpoint whole, not against the trainer's state)."""
  from hrl_mjx.checkpoint import Checkpointer

  os.makedirs(path)
  OmegaConf.save(compose([f"run_dir={path}", "env.episode_length=50", "tau=10"]), os.path.join(path, "config.yaml"),
                 resolve=True)
  with open(os.path.join(path, "metrics.csv"), "w") as f:
    f.write("iteration,env_steps,episodes,episode_return,alpha_mean,alpha_std,success_rate\n"
            "1,400,8.0,1.5,0.5,0.1,0.0\n2,800,16.0,2.5,0.4,0.1,0.25\n")
  import jax

  ckpt = Checkpointer(str(path))  # a device array too, so that the checkpoint names its device (_sharding)
  state = {"w": jax.device_put(np.arange(6.0).reshape(2, 3)), "b": np.zeros(3, np.float32)}
  ckpt.save(2, state, {"episode_return": 2.5})
  ckpt.close()
  return str(path)


def scene_sizes() -> tuple[int, int]:
  """(nq, nv) of the scene render draws a traj with."""
  import mujoco

  model = mujoco.MjModel.from_xml_path(render.SCENE)
  return model.nq, model.nv


def write_traj(path, steps=3, **arrays):
  """An .npz of recorded episodes as render reads it, one episode of `steps` steps; `arrays` replace its own."""
  nq, nv = scene_sizes()
  good = {"s_qpos": np.zeros((steps, 1, nq)), "s_qvel": np.zeros((steps, 1, nv)), "s_alpha": np.zeros((steps, 1))}
  np.savez(path, **(good | arrays))
  return str(path)


@pytest.fixture(scope="module")
def good_run(tmp_path_factory):
  return write_run(tmp_path_factory.mktemp("good") / "run")


def write(path, text):
  with open(path, "wb" if isinstance(text, bytes) else "w") as f:
    f.write(text)


# How each run folder case is made from a copy of the good run (None: the path is left missing).
RUN_CASES = {
    "missing": None,
    "a file": lambda r: (shutil.rmtree(r), write(r, "x")),
    "an empty folder": lambda r: (shutil.rmtree(r), os.mkdir(r)),
    "no config.yaml": lambda r: os.remove(os.path.join(r, "config.yaml")),
    "config.yaml of garbage bytes": lambda r: write(os.path.join(r, "config.yaml"), b"\x00\xff:::{[\n"),
    "config.yaml a list": lambda r: write(os.path.join(r, "config.yaml"), "- 1\n- 2\n"),
    "config.yaml with a bad value": lambda r: write(os.path.join(r, "config.yaml"), "tau: 0\n"),
    "no checkpoints": lambda r: shutil.rmtree(os.path.join(r, "checkpoints")),
    "an empty checkpoints/latest": lambda r: shutil.rmtree(os.path.join(r, "checkpoints", "latest", "2")),
    "truncated checkpoint files": lambda r: truncate_files(os.path.join(r, "checkpoints", "latest", "2")),
    "deleted checkpoint arrays": lambda r: delete_arrays(os.path.join(r, "checkpoints", "latest", "2")),
    "garbage checkpoint metadata": lambda r: write(os.path.join(r, "checkpoints", "latest", "2", "default",
                                                                "_METADATA"), "garbage"),
}


@pytest.fixture(params=list(RUN_CASES))
def bad_run(request, good_run, tmp_path):
  run = str(tmp_path / "run")
  if RUN_CASES[request.param] is not None:
    shutil.copytree(good_run, run)
    RUN_CASES[request.param](run)
  return run


@pytest.fixture
def refused(monkeypatch, capfd, caplog):
  """refused(module, argv, root): the error line of `python -m hrl_mjx.<module> ARGV`'s check (its prevalidate, in
  this process), asserting exit code 2, one line on stderr, no warning logged (the command would print it), no
  traceback and `root` unchanged."""
  def fail(error, code):  # cli.fail, but one that pytest can catch
    print(f"error: {error}", file=sys.stderr)
    raise SystemExit(code)

  def check(module, argv, root):
    monkeypatch.setattr(module, "fail", fail)
    monkeypatch.setattr(app_cli, "fail", fail)  # cli.prevalidate's
    before = tree(root)
    capfd.readouterr()
    caplog.clear()
    with pytest.raises(SystemExit) as exit_:
      module.prevalidate(argv)
    err = capfd.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert exit_.value.code == 2 and len(lines) == 1 and lines[0].startswith("error: "), err
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING], caplog.text
    assert "Traceback" not in err and tree(root) == before
    return lines[0]

  return check


# --- evaluate and render: the run folder ----------------------------------------------------------------


@pytest.mark.parametrize("module", [evaluate, render])
def test_a_bad_run_folder_is_refused_naming_run_dir(module, bad_run, tmp_path, refused):
  line = refused(module, [f"run_dir={bad_run}"], tmp_path)
  assert f"run_dir={bad_run!r} is invalid" in line


@pytest.mark.parametrize("module", [evaluate, render])
def test_a_missing_run_dir_is_refused(module, tmp_path, refused):
  assert "run_dir is missing" in refused(module, [], tmp_path)


def test_the_good_run_passes_every_checker(good_run, tmp_path):
  """The refusals above are not of everything: the same folder, undamaged, passes, and so does a good .npz."""
  assert evaluate.check_args({"run_dir": good_run, "checkpoint": "best"}).checkpoint == "best"
  assert render.check_args({"run_dir": good_run, "camera": "free"}).camera == "free"
  npz = write_traj(tmp_path / "traj.npz")
  assert render.check_args({"traj": npz}).traj == npz


def test_a_checkpoint_written_on_a_gpu_passes(good_run, tmp_path):
  """The check reads a checkpoint onto the host whatever device it names: cuda:99, which this host lacks."""
  import jax

  run = tmp_path / "gpu"
  shutil.copytree(good_run, run)
  sharding = run / "checkpoints" / "latest" / "2" / "default" / "_sharding"
  here = jax.local_devices()[0]
  assert f"{here.platform}:{here.id}" in sharding.read_text()
  sharding.write_text(sharding.read_text().replace(f"{here.platform}:{here.id}", "cuda:99"))
  assert evaluate.check_args({"run_dir": str(run)}).run_dir == str(run)


# --- evaluate and render: their keys ----------------------------------------------------------------------


@pytest.mark.parametrize("arg, key", [
    ("episdes=3", "episdes"), ("episodes=abc", "episodes"), ("episodes=[1]", "episodes"), ("episodes=1.5", "episodes"),
    ("episodes=0", "episodes"), ("episodes=-1", "episodes"), ("episodes=1000000000000", "episodes"),
    ("seed=-1", "seed"), ("seed=abc", "seed"), ("seed=18446744073709551616", "seed"), ("checkpoint=foo", "checkpoint"),
    ("near_start=2", "near_start"), ("near_start=abc", "near_start"), ("near_start=nan", "near_start"),
    ("sample=maybe", "sample"), ("episodes=[1", "episodes"), ("episodes=${nowhere}", "episodes"),
])
def test_evaluate_refuses_a_bad_key_or_value(good_run, arg, key, refused):
  root = os.path.dirname(good_run)
  line = refused(evaluate, [f"run_dir={good_run}", arg], root)
  assert line.startswith(f"error: {key}") or f"unknown key {key!r}" in line


@pytest.mark.parametrize("arg, key", [
    ("epsiodes=2", "epsiodes"), ("width=161", "width"), ("width=0", "width"), ("width=abc", "width"),
    ("height=-2", "height"), ("height=1000000000", "height"), ("fps=0", "fps"), ("fps=nan", "fps"), ("fps=inf", "fps"),
    ("fps=abc", "fps"), ("strip_frames=0", "strip_frames"), ("strip_frames=1.5", "strip_frames"),
    ("camera=top", "camera"), ("camera=[1]", "camera"), ("episodes=0", "episodes"), ("seed=-1", "seed"),
    ("checkpoint=worst", "checkpoint"), ("out=''", "out"), ("out=[1]", "out"),
    ("strip_frames=1000 width=4096 height=4096", "strip_frames"),
])
def test_render_refuses_a_bad_key_or_value(good_run, arg, key, refused):
  root = os.path.dirname(good_run)
  line = refused(render, [f"run_dir={good_run}", *arg.split()], root)
  assert line.startswith(f"error: {key}") or f"unknown key {key!r}" in line


def test_render_names_the_cameras_of_the_scene(good_run, refused):
  line = refused(render, [f"run_dir={good_run}", "camera=top"], os.path.dirname(good_run))
  assert line == "error: camera='top' is invalid: must be one of front, free"


@pytest.mark.parametrize("below", ["", "sub"])
def test_render_refuses_an_out_it_cannot_make(good_run, tmp_path, below, refused):
  """An existing file, or a folder below one."""
  write(tmp_path / "file", "x")
  out = str(tmp_path / "file" / below) if below else str(tmp_path / "file")
  line = refused(render, [f"run_dir={good_run}", f"out={out}"], tmp_path)
  assert line.startswith(f"error: out={out!r} is invalid: must be a folder that can be written or made")


def npy_named_npz(path):
  np.save(str(path) + ".npy", np.zeros(3))
  os.rename(str(path) + ".npy", path)


def truncated_npz(path):
  write_traj(path)
  os.truncate(path, os.path.getsize(path) // 2)


# How each bad traj file is made (None: it is left missing).
TRAJ_CASES = {
    "missing": None,
    "not an npz": lambda p: write(p, b"hello"),
    "a .npy": npy_named_npz,
    "a truncated npz": truncated_npz,
    "an npz without s_alpha": lambda p: np.savez(p, s_qpos=np.zeros((3, 1, scene_sizes()[0])),
                                                 s_qvel=np.zeros((3, 1, scene_sizes()[1]))),
    "an npz of another scene": lambda p: write_traj(p, s_qpos=np.zeros((3, 1, 2))),
    "an npz of no steps": lambda p: write_traj(p, steps=0),
    "an npz of strings": lambda p: write_traj(p, s_qpos=np.full((3, 1, scene_sizes()[0]), "a")),
}


@pytest.mark.parametrize("case", list(TRAJ_CASES))
def test_render_refuses_a_bad_traj(case, tmp_path, refused):
  path = tmp_path / "traj.npz"
  if TRAJ_CASES[case] is not None:
    TRAJ_CASES[case](path)
  line = refused(render, [f"traj={path}"], tmp_path)
  assert line.startswith(f"error: traj={str(path)!r} is invalid")


def test_render_refuses_traj_with_run_dir(good_run, tmp_path, refused):
  np.savez(tmp_path / "t.npz", s_qpos=np.zeros((3, 1, 1)))
  line = refused(render, [f"traj={tmp_path / 't.npz'}", f"run_dir={good_run}"], tmp_path)
  assert "traj and run_dir are both given" in line


def test_a_multirun_checks_every_job(good_run, refused):
  line = refused(render, ["-m", f"run_dir={good_run}", "width=160,161"], os.path.dirname(good_run))
  assert line.startswith("error: width=161 is invalid") and "multirun job 1" in line


def cli(module, *args, env=None):
  return subprocess.run([sys.executable, "-m", module, *args], cwd=ROOT, capture_output=True, text=True, timeout=300,
                        env=dict(os.environ, **(env or {})))


def one_line(proc) -> str:
  lines = [line for line in proc.stderr.splitlines() if line.strip()]
  assert proc.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: "), proc.stderr[-3000:]
  return lines[0]


@pytest.mark.parametrize("module, args, says", [
    ("hrl_mjx.evaluate", ["RUN", "episdes=3"], "unknown key 'episdes'"),  # Hydra's own: six lines, exit code 1
    ("hrl_mjx.evaluate", [], "run_dir is missing"),  # Hydra's own: a traceback
    ("hrl_mjx.render", ["camera=front"], "run_dir is missing"),
])
def test_the_commands_give_one_line(good_run, module, args, says):
  before = tree(os.path.dirname(good_run))
  line = one_line(cli(module, *(f"run_dir={good_run}" if a == "RUN" else a for a in args)))
  assert line.startswith(f"error: {says}") and tree(os.path.dirname(good_run)) == before


def test_a_damaged_checkpoint_is_one_line_from_the_command(good_run, tmp_path):
  """Through the real command: orbax's and tensorstore's errors (and their threads) print nothing more."""
  run = tmp_path / "run"
  shutil.copytree(good_run, run)
  truncate_files(run / "checkpoints" / "latest" / "2")
  before = tree(tmp_path)
  line = one_line(cli("hrl_mjx.evaluate", f"run_dir={run}"))
  assert f"run_dir={str(run)!r} is invalid: its checkpoints/latest/2 cannot be loaded" in line
  assert tree(tmp_path) == before


@pytest.mark.parametrize("module, args", [("hrl_mjx.render", ["traj=none.npz"]),
                                          ("hrl_mjx.evaluate", ["run_dir=none"])])
def test_an_unusable_mujoco_gl_is_one_line(module, args):
  line = one_line(cli(module, *args, env={"MUJOCO_GL": "bogus"}))
  assert line.startswith("error: MUJOCO_GL='bogus' is invalid: must be one of egl, osmesa, glfw, or unset")


def test_the_python_defaults_are_the_commands_defaults():
  """One source of each default: the functions' signatures agree with EvalKeys and RenderKeys, and the YAML files
  hold only the defaults list and Hydra's settings."""
  import inspect

  for function, keys in ((evaluate.evaluate, evaluate.EvalKeys), (render.render, render.RenderKeys),
                         (render.render_traj, render.RenderKeys)):
    defaults = {f.name: f.default for f in dataclasses.fields(keys)}
    for name, p in inspect.signature(function).parameters.items():
      if p.default is not inspect.Parameter.empty:
        assert p.default == defaults[name], (function.__name__, name)
  for name in ("evaluate", "render"):
    assert set(OmegaConf.load(os.path.join(CONFIG_DIR, f"{name}.yaml"))) == {"defaults", "hydra"}


# --- every key, hostile values (hypothesis) ----------------------------------------------------------------

HOSTILE = st.one_of(
    st.none(), st.booleans(), st.integers(), st.integers(min_value=2**62, max_value=2**80), st.integers(max_value=-1),
    st.floats(), st.sampled_from([float("nan"), float("inf"), -float("inf"), 0.0, -0.0, 1e300, 0.5, 2.0, 1.0]),
    st.text(max_size=24), st.text(alphabet="\x00\n\t '\"${}[]=/\\.:é", max_size=8),
    st.sampled_from(["", " ", "???", "${oc.env:HOME}", "${nowhere}", "/", ".", "..", "a" * 300, "a/" + "b" * 300,
                     "latest", "best", "front", "free", "null", "true", "yes"]),
    st.lists(st.integers(), max_size=3), st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


@pytest.fixture(scope="module")
def sandbox(tmp_path_factory):
  """A folder holding a good run, the working directory of each draw (relative paths land there)."""
  root = tmp_path_factory.mktemp("sandbox")
  return str(root), write_run(root / "run")


def accepted_as_typed(keys, key) -> bool:
  """Whether an accepted value is what its annotation says, strictly (bool is no int, nan no number)."""
  value, kind = getattr(keys, key), typing.get_type_hints(type(keys))[key]
  args = typing.get_args(kind)
  if value is None:
    return type(None) in args
  kind = next((a for a in args if a is not type(None)), kind) if type(None) in args else kind
  if typing.get_origin(kind) is typing.Literal:
    return value in typing.get_args(kind)
  if kind is float:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value)
  return type(value) is kind and (kind is not str or value != "")


def check_hostile(module, values, key, root):
  """check_args(values) accepts values[key] as typed or refuses it naming key, and writes nothing."""
  before = tree(root)
  try:
    with contextlib.chdir(root):
      keys = module.check_args(values)
  except UsageError as e:
    assert key in str(e), (key, values[key], str(e))
  else:
    assert accepted_as_typed(keys, key), (key, values[key])
  assert tree(root) == before


@pytest.mark.parametrize("key", [f.name for f in dataclasses.fields(evaluate.EvalKeys)])
@settings(max_examples=25, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(value=HOSTILE)
def test_evaluate_check_args_names_the_key_of_any_bad_value(sandbox, key, value):
  root, run = sandbox
  check_hostile(evaluate, {"run_dir": run, key: value}, key, root)


@pytest.mark.parametrize("key", [f.name for f in dataclasses.fields(render.RenderKeys)])
@settings(max_examples=25, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(value=HOSTILE)
def test_render_check_args_names_the_key_of_any_bad_value(sandbox, key, value):
  root, run = sandbox
  check_hostile(render, {key: value} if key == "traj" else {"run_dir": run, key: value}, key, root)


# --- plots ----------------------------------------------------------------------------------------------------

METRICS_CASES = {
    "an empty metrics.csv": ("", "is empty"),
    "a header only": ("iteration,env_steps,episodes,episode_return\n", "a header and no rows"),
    "garbage bytes": (b"\x00\xff\xfe garbage \x01\n\x89PNG", "is not text"),
    "a cell that is no number": ("iteration,env_steps,episodes,episode_return\n1,400,8,abc\n",
                                 "'abc' in column 'episode_return'"),
    "a ragged row": ("iteration,env_steps,episodes,episode_return\n1,400,8,1.0\n2,800\n", "line 3 has 2 fields"),
    "no episode_return": ("iteration,env_steps,episodes\n1,400,8\n", "no column 'episode_return'"),
    "no alpha columns": ("iteration,env_steps,episodes,episode_return\n1,400,8,1.0\n", "no column 'alpha_mean'"),
}


@pytest.mark.parametrize("case", list(METRICS_CASES))
def test_plots_refuses_malformed_metrics(case, tmp_path, capsys):
  text, says = METRICS_CASES[case]
  run = tmp_path / "run"
  run.mkdir()
  write(run / "metrics.csv", text)
  before = tree(tmp_path)
  assert plots.main([str(run), "--out", str(tmp_path / "out")]) == 2
  lines = capsys.readouterr().err.splitlines()
  assert len(lines) == 1 and lines[0].startswith(f"error: RUN_DIR={str(run)!r} is invalid: its metrics.csv") \
      and says in lines[0], lines
  assert tree(tmp_path) == before
  with pytest.raises(UsageError, match="metrics.csv"):  # the Python API: a ValueError, not numpy's or a KeyError
    plots.plot_alpha_training(str(run)) if case == "no alpha columns" else plots.plot_return(str(run))


def good_metrics_run(path):
  os.makedirs(path)
  write(os.path.join(path, "metrics.csv"), "iteration,env_steps,episodes,episode_return,alpha_mean,alpha_std\n"
        "1,400,8,1.0,0.5,0.1\n2,800,16,2.0,0.5,0.1\n")
  return str(path)


def with_eval_file(name, text, metrics=None):
  """A maker of a run folder that plots reads whole but for eval/<name>."""
  def make(run):
    good_metrics_run(run)
    os.mkdir(os.path.join(run, "eval"))
    write(os.path.join(run, "eval", name), text)
    if metrics:
      write(os.path.join(run, "metrics.csv"), metrics)
  return make


THREE_WEIGHTS = ("iteration,env_steps,episodes,episode_return,alpha_mean,alpha_std,weight_a,weight_b,weight_c\n"
                 "1,400,8,1.0,0.5,0.1,0.2,0.3,0.5\n")  # a run over three sub-tasks: plots draws their weights
# How each bad RUN_DIR is made (None: it is left missing), and what the error says.
PLOTS_RUN_CASES = {
    "missing": (None, "holds no metrics.csv"),
    "a file": (lambda r: write(r, "x"), "holds no metrics.csv"),
    "an empty folder": (os.mkdir, "holds no metrics.csv"),
    "config.yaml of garbage bytes": (lambda r: (good_metrics_run(r), write(os.path.join(r, "config.yaml"), b"\xff\x00{[")),
                                     "config.yaml is not readable YAML"),
    "a bad summary.json": (with_eval_file("summary.json", "{nope"), "eval/summary.json cannot be read"),
    "an alpha_trace.csv that is no number": (with_eval_file("alpha_trace.csv", "episode,t,alpha\n0,0,x\n"),
                                             "eval/alpha_trace.csv line 2"),
    "a weights_mean.csv without its sd": (with_eval_file("weights_mean.csv", "t,weight_a_mean\n0,0.5\n", THREE_WEIGHTS),
                                          "eval/weights_mean.csv has no column 'weight_a_sd'"),
}


@pytest.mark.parametrize("case", list(PLOTS_RUN_CASES))
def test_plots_refuses_a_bad_run_folder(case, tmp_path, capsys):
  make, says = PLOTS_RUN_CASES[case]
  run = str(tmp_path / "run")
  if make is not None:
    make(run)
  before = tree(tmp_path)
  assert plots.main([run, "--out", str(tmp_path / "out")]) == 2
  lines = capsys.readouterr().err.splitlines()
  assert len(lines) == 1 and lines[0].startswith("error: RUN_DIR") and run in lines[0] and says in lines[0], lines
  assert tree(tmp_path) == before


@pytest.mark.parametrize("below", ["", "sub"])
def test_plots_refuses_an_out_it_cannot_make(below, tmp_path, capsys):
  run = good_metrics_run(tmp_path / "run")
  write(tmp_path / "file", "x")
  out = str(tmp_path / "file" / below) if below else str(tmp_path / "file")
  before = tree(tmp_path)
  assert plots.main([run, "--out", out]) == 2
  lines = capsys.readouterr().err.splitlines()
  assert len(lines) == 1 and lines[0].startswith(f"error: --out={out!r} is invalid"), lines
  assert tree(tmp_path) == before


@pytest.mark.parametrize("args, says", [
    ([], "error: the following arguments are required: RUN_DIR"),
    (["RUN", "--band", "iqr"], "error: argument --band: invalid choice: 'iqr' (choose from 'minmax', 'std')"),
])
def test_plots_refuses_bad_arguments_in_one_line(args, says, tmp_path, capsys):
  run = good_metrics_run(tmp_path / "run")
  with pytest.raises(SystemExit) as exit_:
    plots.main([run if a == "RUN" else a for a in args])
  assert exit_.value.code == 2 and capsys.readouterr().err.splitlines() == [says]
  assert not (tmp_path / "run" / "plots").exists()


def test_check_command_is_what_prevalidate_runs(good_run):
  """The in-process checks above drive prevalidate; check_command is the same check for Python callers."""
  with pytest.raises(UsageError, match="^episodes=0 is invalid"):
    check_command([f"run_dir={good_run}", "episodes=0"], "evaluate", evaluate.check_args)
  check_command([f"run_dir={good_run}", "episodes=3"], "evaluate", evaluate.check_args)
