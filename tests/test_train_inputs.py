"""Hostile input to `python -m hrl_mjx.train`: overwrite, resume of a damaged run, OS errors, MUJOCO_GL, bad syntax, and
every config key against drawn values. A refusal is one line `error: ...` naming the key, exit code 2 (a UsageError in
Python), and the disk as it was. Nothing here compiles: run folders are written file by file, their checkpoints a toy
tree saved by orbax, and training itself is replaced (a stand-in for trainer.train where a test needs a run's life)."""

import csv
import dataclasses
import hashlib
import math
import os
import re
import shutil
import subprocess
import sys
import types
import typing

import numpy as np
import pytest
from flax import struct
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from omegaconf import OmegaConf

from cli_utils import ROOT, delete_arrays, truncate_files
from hrl_mjx import runs, train, trainer
from hrl_mjx.cli import ALGO_KEYS, UsageError, build_configs, compose
from hrl_mjx.config import TrainConfig
from hrl_mjx.tasks.grasp.config import GraspConfig

# One iteration of 8 envs * 5 windows * tau 10 = 400 steps.
TINY = ["tau=10", "envs=8", "env.episode_length=50", "algo.windows_per_iter=5", "algo.worker_hidden=[16]",
        "algo.manager_hidden=[8]", "algo.num_minibatches=2"]
METRICS_HEAD = "iteration,env_steps,episodes,episode_return\n"


def tree(root, times=True) -> dict:
  """{path: (size, sha256, mtime)} of every file and folder under root, root included (folders: size and hash None);
  times=False leaves the times out."""
  def entry(path, is_file):
    digest = hashlib.sha256(open(path, "rb").read()).hexdigest() if is_file else None
    return (os.path.getsize(path) if is_file else None, digest, os.lstat(path).st_mtime_ns if times else None)

  out = {".": entry(root, False)}
  for folder, dirs, files in os.walk(root):
    for name in dirs + files:
      path = os.path.join(folder, name)
      out[os.path.relpath(path, root)] = entry(path, name in files)
  return out


@struct.dataclass
class ToyState:
  """What the run folder's code reads of a TrainState: its iteration; and an array to checkpoint."""
  iteration: np.ndarray
  w: np.ndarray


def write_run(path) -> str:
  """A run folder as a training of iteration 2 leaves it, and as evaluate adds to it: config.yaml, metrics.csv, tb/,
  eval/, and latest and best checkpoints of a toy state."""
  from hrl_mjx.checkpoint import Checkpointer

  os.makedirs(path)
  config = compose([*TINY, "total_steps=800", f"run_dir={path}"])
  OmegaConf.save(config, os.path.join(path, "config.yaml"), resolve=True)
  write(os.path.join(path, "metrics.csv"), METRICS_HEAD + "1,400,8.0,1.5\n2,800,16.0,2.5\n")
  os.makedirs(os.path.join(path, "tb"))
  write(os.path.join(path, "tb", "events.out.tfevents.1.old"), b"the old run's events")
  os.makedirs(os.path.join(path, "eval"))
  write(os.path.join(path, "eval", "summary.json"), '{"step": 2}')
  ckpt = Checkpointer(str(path))
  ckpt.save(2, ToyState(iteration=np.int32(2), w=np.arange(3.0)), {"episode_return": 2.5})
  ckpt.close()
  return str(path)


def write(path, text):
  with open(path, "wb" if isinstance(text, bytes) else "w") as f:
    f.write(text)


@pytest.fixture(scope="module")
def good_run(tmp_path_factory):
  return write_run(tmp_path_factory.mktemp("good") / "run")


@pytest.fixture
def old_run(good_run, tmp_path):
  """A copy of the good run that a test may change."""
  run = str(tmp_path / "run")
  shutil.copytree(good_run, run)
  return run


class TrainingReached(AssertionError):
  """A check let the input through to training."""


@pytest.fixture
def command(monkeypatch, capfd):
  """command(argv): the error line of `python -m hrl_mjx.train ARGV`, run in this process but for Hydra (its
  prevalidate, then main's body), asserting exit code 2, one line on stderr and no traceback. Training is replaced by
  TrainingReached: a check that lets the input through fails the test before anything compiles."""
  def fail(error, code):  # cli.fail, but one that pytest can catch
    print(f"error: {error}", file=sys.stderr)
    raise SystemExit(code)

  def reached(*args, **kwargs):
    raise TrainingReached("the input reached training")

  monkeypatch.setattr(train, "fail", fail)
  monkeypatch.setattr(trainer, "train", reached)

  def check(argv):
    capfd.readouterr()
    with pytest.raises(SystemExit) as exit_:
      train.prevalidate(argv)
      cfg = compose([a for a in argv if a not in ("-m", "--multirun")])
      try:
        cfg = train.resolve_resume(cfg, argv) if cfg.resume else cfg
        train.run(cfg, run_dir=cfg.run_dir, progress=False)
      except UsageError as e:
        fail(e, 2)
    err = capfd.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert exit_.value.code == 2 and len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    return lines[0]

  return check


def cli(*args, env=None):
  return subprocess.run([sys.executable, "-m", "hrl_mjx.train", *args], cwd=ROOT, capture_output=True, text=True,
                        timeout=300, env=dict(os.environ, **(env or {})))


def one_line(proc) -> str:
  lines = [line for line in proc.stderr.splitlines() if line.strip()]
  assert proc.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: "), proc.stderr[-3000:]
  return lines[0]


# --- overwrite ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("arg, says", [
    ("tau=0", "tau=0 is invalid"), ("env.c1=1", "env.c1=1.0 is invalid"),
    ("logger=mlflow", "logger='mlflow' is invalid"),
    ("manager_action=choice reacher_run=/nowhere gripper_run=/nowhere", "reacher_run='/nowhere' is invalid"),
    ("LOCKED", "is in use by pid"),
])
def test_a_refused_overwrite_leaves_the_old_run_byte_identical(old_run, arg, says, command):
  """A bad value of the config or the env, a bad logger, a skill run that is none, a folder a live training holds:
  refused by the command and by run(), every old file as it was (names, sizes, contents, times)."""
  lock = runs.RunLock(old_run) if arg == "LOCKED" else None
  try:
    before = tree(old_run)
    argv = [*TINY, "total_steps=400", f"run_dir={old_run}", "overwrite=true", *([] if lock else arg.split())]
    assert says in command(argv)
    assert tree(old_run) == before
    with pytest.raises(UsageError, match=re.escape(says)):
      train.run(compose(argv), progress=False)
    assert tree(old_run) == before
  finally:
    if lock:
      lock.release()


def stand_in_training(run_dir, fails=None, listed=None):
  """trainer.train as the CLI calls it, for one iteration of a toy state: start_fn, then (unless `fails`, an exception
  raised instead) a metrics row and iteration_fn, which checkpoints. `listed` gets run_dir's listing after start_fn."""
  def fake(env, cfg, progress_fn, *, devices, worker, start_fn, iteration_fn):
    state = start_fn(ToyState(iteration=np.int32(0), w=np.zeros(3)))
    if listed is not None:
      listed.append(sorted(os.listdir(run_dir)))
    if fails is not None:
      raise fails
    row = {"iteration": 1, "env_steps": 400, "episodes": 8.0, "sps": 1.0, "wall_s": 1.0, "episode_return": 1.0,
           "episode_alpha_mean": 0.5}
    progress_fn(row["env_steps"], row)
    iteration_fn(state.replace(iteration=np.int32(1)), row)
    return None, None, [row]
  return fake


def test_overwrite_replaces_the_old_run_once_the_new_one_has_a_checkpoint(old_run, monkeypatch):
  """While the new run starts, the old one waits in RUN_DIR/.old_run; after the new run's first checkpoint the folder
  holds the new run alone: no old checkpoint (latest or best, though the old best scored higher), TensorBoard
  events, metrics rows or eval/ beside it."""
  listed = []
  monkeypatch.setattr(trainer, "train", stand_in_training(old_run, listed=listed))
  train.run(compose([*TINY, "total_steps=400", "seed=7", f"run_dir={old_run}", "overwrite=true"]), progress=False)
  assert listed == [[".lock", runs.OLD_RUN, "checkpoints", "config.yaml", "tb"]]
  assert sorted(os.listdir(old_run)) == ["checkpoints", "config.yaml", "metrics.csv", "tb"]
  assert OmegaConf.load(os.path.join(old_run, "config.yaml")).seed == 7
  assert [r["iteration"] for r in csv.DictReader(open(os.path.join(old_run, "metrics.csv")))] == ["1"]
  assert os.listdir(os.path.join(old_run, "checkpoints", "latest")) == ["1"]
  assert os.listdir(os.path.join(old_run, "checkpoints", "best")) == ["1"]
  events = os.listdir(os.path.join(old_run, "tb"))
  assert len(events) == 1 and not events[0].endswith(".old"), events


@pytest.mark.parametrize("error", [RuntimeError("the compile failed"),
                                   trainer.TrainingDiverged("non-finite worker_policy_loss at iteration 1")],
                         ids=["an error", "divergence"])
def test_a_new_run_that_fails_before_its_first_checkpoint_puts_the_old_one_back(old_run, monkeypatch, error):
  before = tree(old_run, times=False)
  monkeypatch.setattr(trainer, "train", stand_in_training(old_run, fails=error))
  with pytest.raises(type(error)) as raised:
    train.run(compose([*TINY, "total_steps=400", f"run_dir={old_run}", "overwrite=true"]), progress=False)
  assert tree(old_run, times=False) == before  # no .old_run, no .lock, none of the new run's files
  if isinstance(error, trainer.TrainingDiverged):
    assert str(raised.value).endswith(f"no checkpoint was written yet in {old_run}; "
                                      "the run it was to replace is put back")


def test_set_aside_finishes_what_a_kill_cut_short(old_run):
  """A kill during the move, during the new run's start, or while the old run is dropped leaves a folder that the next
  overwrite takes up; until then the folder counts as holding a run, so a plain training is refused."""
  whole = tree(old_run, times=False)
  moving = os.path.join(old_run, runs.OLD_RUN + ".moving")
  os.mkdir(moving)  # killed after two of the five names had moved
  for name in ("checkpoints", "eval"):
    os.rename(os.path.join(old_run, name), os.path.join(moving, name))
  runs.set_aside(old_run)
  assert os.listdir(old_run) == [runs.OLD_RUN]
  assert tree(os.path.join(old_run, runs.OLD_RUN), times=False) == whole
  write(os.path.join(old_run, "config.yaml"), "a new run's start, then killed")
  assert runs.holds_run(old_run)
  with pytest.raises(UsageError, match="already holds a run"):
    runs.check_run_dir(old_run, resuming=False, overwrite=False)
  runs.set_aside(old_run)  # the next overwrite: the killed start goes, the old run stays aside
  assert os.listdir(old_run) == [runs.OLD_RUN]
  runs.put_back(old_run)
  assert tree(old_run, times=False) == whole
  runs.set_aside(old_run)
  os.rename(os.path.join(old_run, runs.OLD_RUN), os.path.join(old_run, runs.OLD_RUN + ".dropping"))  # killed mid-drop
  runs.set_aside(old_run)
  assert os.listdir(old_run) == [runs.OLD_RUN]
  runs.drop_old_run(old_run)
  assert os.listdir(old_run) == []


# --- resume of a damaged run ---------------------------------------------------------------------------------

STEP = os.path.join("checkpoints", "latest", "2")
UNLOADABLE = "its checkpoints/latest/2 cannot be loaded"
# How each damaged run is made from a copy of the good one, and what the refusal says.
RESUME_CASES = {
    "config.yaml of garbage bytes": (lambda r: write(os.path.join(r, "config.yaml"), b"\x00\xff:::{[\n"),
                                     "its config.yaml is not readable YAML"),
    "config.yaml a list": (lambda r: write(os.path.join(r, "config.yaml"), "- 1\n- 2\n"), "holds a list"),
    "config.yaml with a bad value": (lambda r: write(os.path.join(r, "config.yaml"), "tau: 0\n"),
                                     "its config.yaml says tau=0 is invalid"),
    "no checkpoint": (lambda r: shutil.rmtree(os.path.join(r, STEP)), "it holds no checkpoint"),
    "truncated checkpoint files": (lambda r: truncate_files(os.path.join(r, STEP)), UNLOADABLE),
    "deleted checkpoint arrays": (lambda r: delete_arrays(os.path.join(r, STEP)), UNLOADABLE),
    "garbage checkpoint metadata": (lambda r: write(os.path.join(r, STEP, "default", "_METADATA"), "garbage"),
                                    UNLOADABLE),
    "metrics.csv of garbage bytes": (lambda r: write(os.path.join(r, "metrics.csv"), b"\xff\x00\xfe garbage"),
                                     "its metrics.csv is not text"),
    "metrics.csv without iteration": (lambda r: write(os.path.join(r, "metrics.csv"), "step,episodes\n1,8\n"),
                                      "its metrics.csv has no column 'iteration'"),
    "an iteration that is no integer": (lambda r: write(os.path.join(r, "metrics.csv"), METRICS_HEAD + "x,400,8,1\n"),
                                        "row 1 has iteration 'x', which is no integer"),
    "episodes that are no number": (lambda r: write(os.path.join(r, "metrics.csv"), METRICS_HEAD + "1,400,abc,1\n"),
                                    "row 1 has episodes 'abc', which is no number"),
    "a ragged row": (lambda r: write(os.path.join(r, "metrics.csv"), METRICS_HEAD + "1,400,8,1\n2,800\n"),
                     "line 3 has 2 fields, its header 4"),
    "a column twice": (lambda r: write(os.path.join(r, "metrics.csv"), "iteration,episodes,episodes\n1,8,8\n"),
                       "has the column 'episodes' twice"),
    "an unclosed quote": (lambda r: write(os.path.join(r, "metrics.csv"), METRICS_HEAD + '1,400,"8,1\n'),
                          "its metrics.csv cannot be read"),
}


@pytest.mark.parametrize("case", list(RESUME_CASES))
def test_a_resume_of_a_damaged_run_changes_nothing(old_run, case, command):
  make, says = RESUME_CASES[case]
  make(old_run)
  before = tree(old_run)
  line = command([f"resume={old_run}", "total_steps=1200"])
  assert line.startswith(f"error: resume={old_run!r} is invalid: ") and says in line, line
  assert tree(old_run) == before


def test_a_resume_of_the_undamaged_run_passes_every_check(old_run, command):
  """The refusals above are not of everything: the same folder, whole, reaches training."""
  with pytest.raises(TrainingReached):
    command([f"resume={old_run}", "total_steps=1200"])


def test_the_metrics_a_resume_keeps_are_read_as_before(old_run):
  """metrics_rows, which start() rewrites metrics.csv from, reads a good file as csv.DictReader does."""
  write(os.path.join(old_run, "metrics.csv"), METRICS_HEAD + "1,400,8.0,1.5\n\n2,800,16.0,nan\n")
  header, rows = runs.metrics_rows(old_run)
  assert header == METRICS_HEAD.strip().split(",")
  assert rows == list(csv.DictReader(open(os.path.join(old_run, "metrics.csv"))))
  write(os.path.join(old_run, "metrics.csv"), "")
  assert runs.metrics_rows(old_run) == (None, [])
  os.remove(os.path.join(old_run, "metrics.csv"))
  assert runs.metrics_rows(old_run) == (None, [])


# --- OS errors -----------------------------------------------------------------------------------------------

def read_only(path):
  """A folder below a read-only one (pytest's clean-up of tmp_path makes it writable again to remove it)."""
  os.mkdir(path)
  os.chmod(path, 0o555)
  if os.access(path, os.W_OK):
    os.chmod(path, 0o755)
    pytest.skip("chmod does not keep this user (root) out of a folder")
  return str(path / "run")


# How each run_dir is made under tmp_path, and why it is refused.
OS_CASES = {
    "an existing file": (lambda t: (write(t / "file", "x"), str(t / "file"))[1], "it is a file"),
    "a folder below a file": (lambda t: (write(t / "file", "x"), str(t / "file" / "run"))[1], "is a file"),
    "a name too long": (lambda t: str(t / ("a" * 300) / "run"), "a name in it is longer than"),
    "a read-only parent": (lambda t: read_only(t / "ro"), "is read-only"),
}


@pytest.mark.parametrize("case", list(OS_CASES))
@pytest.mark.parametrize("multirun", [False, True], ids=["run", "multirun"])
def test_a_run_dir_the_os_refuses_is_one_line_and_leaves_nothing(tmp_path, case, multirun, command):
  make, says = OS_CASES[case]
  run_dir = make(tmp_path)
  before = tree(tmp_path)
  argv = ["-m", *TINY, "seed=0,1"] if multirun else TINY
  line = command([*argv, f"run_dir={run_dir}"])
  assert line.startswith(f"error: run_dir={run_dir!r} is invalid: must be a folder that can be written or made") \
      and says in line, line
  assert tree(tmp_path) == before
  if not multirun:
    with pytest.raises(UsageError, match=re.escape(says)):
      train.run(compose([*TINY, f"run_dir={run_dir}"]), progress=False)
    assert tree(tmp_path) == before


# --- MUJOCO_GL and syntax ------------------------------------------------------------------------------------

def test_an_unusable_mujoco_gl_is_one_line(tmp_path):
  line = one_line(cli("tau=10", f"run_dir={tmp_path / 'run'}", env={"MUJOCO_GL": "bogus"}))
  assert line.startswith("error: MUJOCO_GL='bogus' is invalid: must be one of egl, osmesa, glfw, or unset")
  assert os.listdir(tmp_path) == []


@pytest.mark.parametrize("argv, key", [
    (["tau=[1"], "tau"), (["-m", "tau=[1"], "tau"),
    (["-m", "tau=5,10", "algo.worker_hidden=[16"], "algo.worker_hidden"),
    (["env.c1='a"], "env.c1"), (["seed=${"], "seed"), (["run_dir={a:"], "run_dir"),
])
def test_bad_override_syntax_names_the_key(argv, key, command):
  line = command(argv)
  assert line.startswith(f"error: {key}: ") and "is no valid override" in line, line
  with pytest.raises(UsageError, match=f"^{re.escape(key)}: "):
    compose([a for a in argv if a != "-m"])


@pytest.mark.parametrize("arg", ["env.object_x=[1]", "env.object_x=[]", "env.home_hand=[0.2,0.1]",
                                 "env.object_y=[0.1,0.2,0.3]"])
def test_a_tuple_of_the_wrong_length_names_the_key(arg):
  with pytest.raises(UsageError, match=f"^{re.escape(arg.split('=')[0])}=.* is invalid: must be a list of"):
    build_configs(compose([arg]))


# --- every key, hostile values (hypothesis) -------------------------------------------------------------------

def config_keys() -> list[tuple[str, str, typing.Any]]:
  """(override key, field name, annotation) of every TrainConfig field (episode_length: the env's) and every env.*
  field of the grasp task."""
  hints, env_hints = typing.get_type_hints(TrainConfig), typing.get_type_hints(GraspConfig)
  keys = [(f"algo.{f.name}" if f.name in ALGO_KEYS else f.name, f.name, hints[f.name])
          for f in dataclasses.fields(TrainConfig) if f.name != "episode_length"]
  return keys + [(f"env.{f.name}", f.name, env_hints[f.name]) for f in dataclasses.fields(GraspConfig)]


KEYS = config_keys()


def hydra_value(value) -> str:
  """`value` in Hydra's override syntax: strings quoted (a quote and the backslashes before it escaped), lists and
  dicts as [..] and {..}."""
  if value is None:
    return "null"
  if isinstance(value, bool):
    return str(value).lower()
  if isinstance(value, float) and not math.isfinite(value):
    return str(value)  # nan, inf, -inf
  if isinstance(value, (int, float)):
    return repr(value)
  if isinstance(value, str):
    quoted = re.sub(r"(\\*)'", lambda m: m.group(1) * 2 + "\\'", value)
    return "'" + re.sub(r"(\\+)$", lambda m: m.group(1) * 2, quoted) + "'"
  if isinstance(value, list):
    return "[" + ",".join(hydra_value(v) for v in value) + "]"
  return "{" + ",".join(f"{k}:{hydra_value(v)}" for k, v in value.items()) + "}"


ODD = "\x00\n\t '\"${}[]=,/\\.:é()~+@"
VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(), st.integers(min_value=2**62, max_value=2**80), st.integers(max_value=-1),
    st.floats(), st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e300, 5e-324, 0.5, 1.0, 2.0]),
    st.text(max_size=16), st.text(alphabet=ODD, max_size=8),
    st.sampled_from(["", " ", "???", "${oc.env:HOME}", "${nowhere}", "${tau}", "1e3", "true", "yes", "null", "nan",
                     "a" * 300, "newton", "joint", "flat", "choice", "tanh", "linear"]),
    st.lists(st.one_of(st.integers(), st.floats(), st.text(max_size=4)), max_size=4),
    st.dictionaries(st.text(alphabet="abc", min_size=1, max_size=3), st.integers(), max_size=2),
)
# An override as typed: a drawn value in Hydra's syntax, or raw text as it comes, which the parser may refuse.
OVERRIDES = st.one_of(VALUES.map(hydra_value), st.text(alphabet=ODD + "abc019-", max_size=10))


def has_type(value, hint) -> bool:
  """Whether `value` is of the annotation `hint`, strictly: a bool is no int, an int no float, nan no float."""
  origin, args = typing.get_origin(hint), typing.get_args(hint)
  if origin in (typing.Union, types.UnionType):
    return any(has_type(value, a) for a in args)
  if hint is type(None):
    return value is None
  if origin is tuple:
    if not isinstance(value, tuple):
      return False
    if len(args) == 2 and args[1] is Ellipsis:
      return all(has_type(v, args[0]) for v in value)
    return len(value) == len(args) and all(has_type(v, a) for v, a in zip(value, args))
  if hint is float:
    return type(value) is float and math.isfinite(value)
  return type(value) is hint


@pytest.mark.parametrize("key, name, hint", KEYS, ids=[k for k, _, _ in KEYS])
@settings(max_examples=2, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(text=OVERRIDES)
def test_every_key_takes_a_value_as_typed_or_names_itself(key, name, hint, text):
  """compose and build_configs either accept KEY=TEXT, the value then of the field's annotated type, or raise a
  UsageError naming the key (its field name, or env.NAME); never another exception."""
  try:
    train_cfg, env_cfg = build_configs(compose([f"{key}={text}"]))
  except UsageError as e:
    assert re.search(rf"(?<![A-Za-z0-9_]){re.escape(name)}(?![A-Za-z0-9_])", str(e)), (key, text, str(e))
  else:
    value = getattr(env_cfg if key.startswith("env.") else train_cfg, name)
    assert has_type(value, hint), (key, text, value)
