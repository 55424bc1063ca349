"""Reliability: exact resume, determinism, SIGTERM, damaged checkpoints, divergence.

All runs use test_cli's TINY config, so they share its compilation through the persistent cache.
"""

import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import orbax.checkpoint as ocp
import pytest

from cli_utils import ROOT, STEPS_PER_ITER, TINY, cli, read_csv, train

TIMING = {"sps", "wall_s"}


def rows_without_timing(run_dir):
  return [{k: v for k, v in r.items() if k not in TIMING} for r in read_csv(os.path.join(run_dir, "metrics.csv"))]


def params(run_dir, step):
  tree = ocp.StandardCheckpointer().restore(os.path.join(run_dir, "checkpoints", "latest", str(step), "default"))
  return tree["worker_params"], tree["manager_params"], tree["normalizer"]


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
  run_dir = str(tmp_path_factory.mktemp("rel") / "full")
  train(run_dir, 4)
  return run_dir


def assert_trees_equal(a, b):
  import jax
  la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
  assert len(la) == len(lb) and len(la) > 0
  for x, y in zip(la, lb):
    np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_resume_continues_from_latest_bit_exact(full_run, tmp_path):
  """A run of 2 iterations resumed to 4 appends rows 3 and 4 and keeps checkpoint 4 alone, with the rows and
  parameters of the uninterrupted 4-iteration run."""
  half = str(tmp_path / "half")
  train(half, 2)
  cli("hrl_mjx.train", f"resume={half}", f"total_steps={4 * STEPS_PER_ITER}")
  rows = read_csv(os.path.join(half, "metrics.csv"))
  assert [int(r["iteration"]) for r in rows] == [1, 2, 3, 4] and float(rows[-1]["episodes"]) == 32 * 4
  assert os.listdir(os.path.join(half, "checkpoints", "latest")) == ["4"]
  assert rows_without_timing(half) == rows_without_timing(full_run)
  assert_trees_equal(params(half, 4), params(full_run, 4))


def test_same_seed_same_metrics(full_run, trained):
  """Two processes, same seed: identical rows (the shared run is longer; its first rows must match)."""
  assert rows_without_timing(trained)[:4] == rows_without_timing(full_run)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_signal_finishes_iteration_checkpoints_and_exits(tmp_path, sig):
  run_dir = tmp_path / "sig"
  proc = subprocess.Popen([sys.executable, "-m", "hrl_mjx.train", *TINY, f"total_steps={1000 * STEPS_PER_ITER}",
                           f"run_dir={run_dir}"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
  csv_path = run_dir / "metrics.csv"
  deadline = time.time() + 300
  while time.time() < deadline and (not csv_path.exists() or len(read_csv(csv_path)) < 2):
    time.sleep(0.5)
  proc.send_signal(sig)
  _, err = proc.communicate(timeout=120)
  assert proc.returncode == 0, err[-2000:]
  done = len(read_csv(csv_path))
  assert 2 <= done < 1000
  assert os.listdir(run_dir / "checkpoints" / "latest") == [str(done)]
  assert f"resume={run_dir}" in err and f"stopped by signal {int(sig)}" in err


def test_damaged_checkpoint_is_a_clear_error(full_run, tmp_path):
  broken = tmp_path / "broken"
  shutil.copytree(full_run, broken)
  step_dir = broken / "checkpoints" / "latest" / "4" / "default"
  for root, _, files in os.walk(step_dir):
    for name in files:
      if name != "_METADATA":
        with open(os.path.join(root, name), "r+b") as f:
          f.truncate(max(os.path.getsize(os.path.join(root, name)) // 3, 1))
  before = {f: (broken / f).read_text() for f in ("config.yaml", "metrics.csv")}
  proc = cli("hrl_mjx.train", f"resume={broken}", f"total_steps={5 * STEPS_PER_ITER}", check=False)
  lines = [line for line in proc.stderr.splitlines() if line.strip()]
  assert proc.returncode == 2 and len(lines) == 1 and "cannot be loaded" in lines[0], proc.stderr[-2000:]
  assert {f: (broken / f).read_text() for f in before} == before  # nothing on disk touched


def test_checkpoint_older_than_a_state_field_restores_the_rest(full_run, tmp_path):
  """A checkpoint written before Runner gained its ep_alpha fields: everything it holds comes back, the two
  new fields come from the template (a fresh state). A tree that differs otherwise is still refused."""
  from hrl_mjx.checkpoint import CheckpointError, Checkpointer

  tree = ocp.StandardCheckpointer().restore(os.path.join(full_run, "checkpoints", "latest", "4", "default"))
  old = {**tree, "runner": {k: v for k, v in tree["runner"].items() if not k.startswith("ep_alpha")}}
  assert set(tree["runner"]) - set(old["runner"]) == {"ep_alpha_sum", "ep_alpha_start"}
  ckpt = Checkpointer(str(tmp_path / "old"))
  ckpt.save(4, old)
  like = {**tree, "runner": {**tree["runner"], "ep_alpha_sum": np.full_like(tree["runner"]["ep_alpha_sum"], 7.0),
                             "ep_alpha_start": np.full_like(tree["runner"]["ep_alpha_start"], 8.0)}}
  restored, step = ckpt.restore(like)
  assert step == 4
  np.testing.assert_array_equal(restored["runner"]["ep_alpha_sum"], 7.0)
  np.testing.assert_array_equal(restored["runner"]["ep_alpha_start"], 8.0)
  assert_trees_equal({k: v for k, v in restored.items() if k != "runner"}, {k: v for k, v in tree.items() if k != "runner"})
  assert_trees_equal(restored["runner"]["env_state"], tree["runner"]["env_state"])
  import jax  # evaluate passes an abstract template (jax.eval_shape): the new fields come back as zeros

  abstract, _ = ckpt.restore(jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype), like))
  np.testing.assert_array_equal(abstract["runner"]["ep_alpha_sum"], 0.0)
  assert_trees_equal(abstract["runner"]["env_state"], tree["runner"]["env_state"])
  renamed = {**like, "runner": {("T" if k == "t" else k): v for k, v in like["runner"].items()}}
  with pytest.raises(CheckpointError, match="cannot be loaded"):
    ckpt.restore(renamed)
  ckpt.close()


def test_checkpoint_written_on_a_gpu_loads_on_this_host(full_run, tmp_path):
  """orbax records each array's device in the checkpoint (cuda:0 on a GPU machine). A run trained on a GPU
  must evaluate and render on a CPU: restore places every leaf here, whether the template is abstract
  (evaluate's jax.eval_shape) or host arrays (the multi-process restore's numpy zeros). The checkpoint
  here names a device this host lacks (cuda:99)."""
  import jax

  from hrl_mjx.checkpoint import Checkpointer

  shutil.copytree(os.path.join(full_run, "checkpoints"), tmp_path / "gpu" / "checkpoints")
  sharding = tmp_path / "gpu" / "checkpoints" / "latest" / "4" / "default" / "_sharding"
  here = jax.local_devices()[0]
  text = sharding.read_text()
  device = f"{here.platform}:{here.id}"
  assert device in text and "cuda:99" not in text
  sharding.write_text(text.replace(device, "cuda:99"))
  tree = ocp.StandardCheckpointer().restore(os.path.join(full_run, "checkpoints", "latest", "4", "default"))
  ckpt = Checkpointer(str(tmp_path / "gpu"))
  for like in (jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype), tree), jax.tree.map(np.zeros_like, tree)):
    restored, step = ckpt.restore(like)
    assert step == 4
    assert_trees_equal(restored, tree)
    assert {d for x in jax.tree.leaves(restored) for d in x.devices()} == {here}
  ckpt.close()


def test_resume_by_a_newer_version_adds_its_columns_past_a_half_written_checkpoint(full_run, tmp_path):
  """A run whose metrics.csv predates a metric (here its episode_alpha columns are cut out) and whose last save
  was killed (kill -9 leaves orbax's temporary folder of the next step): resumed, it continues from the last
  whole checkpoint; the header gains the columns, the older rows stay as they were with those cells blank, the
  new row has numbers."""
  import csv

  run_dir = tmp_path / "older"
  shutil.copytree(full_run, run_dir)
  partial = run_dir / "checkpoints" / "latest" / "5.orbax-checkpoint-tmp-1234"
  shutil.copytree(run_dir / "checkpoints" / "latest" / "4", partial)
  shutil.rmtree(partial / "default")
  rows = read_csv(run_dir / "metrics.csv")
  cut = [k for k in rows[0] if k.startswith("episode_alpha")]
  assert len(cut) == 3
  kept = [k for k in rows[0] if k not in cut]
  with open(run_dir / "metrics.csv", "w", newline="") as f:
    w = csv.DictWriter(f, fieldnames=kept, extrasaction="ignore")
    w.writeheader()
    w.writerows(rows)
  cli("hrl_mjx.train", f"resume={run_dir}", f"total_steps={5 * STEPS_PER_ITER}")
  after = read_csv(run_dir / "metrics.csv")
  assert [int(r["iteration"]) for r in after] == [1, 2, 3, 4, 5]
  assert list(after[0]) == kept + cut
  assert [{k: r[k] for k in kept} for r in after[:4]] == [{k: r[k] for k in kept} for r in rows]
  assert all(r[k] == "" for r in after[:4] for k in cut)
  assert all(np.isfinite(float(after[4][k])) for k in ("episode_return", "alpha_mean"))
  assert all(after[4][k] != "" for k in cut)
  steps = os.listdir(run_dir / "checkpoints" / "latest")
  assert "5" in steps and "4" not in steps, steps  # (the killed save's folder may stay beside them)


def test_divergence_stops_with_one_line_and_keeps_no_bad_checkpoint(tmp_path):
  run_dir = tmp_path / "nan"
  proc = train(run_dir, 6, "lr=1e12", "manager_lr=1e12", "checkpoint_every=1", check=False)
  lines = [line for line in proc.stderr.splitlines() if line.strip() and "it/s" not in line and "step/s" not in line]
  assert proc.returncode == 3, proc.stderr[-2000:]
  assert len(lines) == 1 and "non-finite" in lines[0] and "at iteration" in lines[0]
  failed = int(lines[0].split("at iteration ")[1].split(":")[0])
  latest = run_dir / "checkpoints" / "latest"
  kept = [int(s) for s in os.listdir(latest) if s.isdigit()] if latest.exists() else []
  assert all(s < failed for s in kept)


@pytest.mark.parametrize("arg", ["algo.epoch=3", "env.c4=1"])
def test_mistyped_nested_key_one_line_exit_2(tmp_path, arg):
  proc = cli("hrl_mjx.train", arg, f"run_dir={tmp_path / 'r'}", check=False)
  lines = [line for line in proc.stderr.splitlines() if line.strip()]
  assert proc.returncode == 2 and len(lines) == 1 and arg.split("=")[0] in lines[0]
  assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("flags, expected", [
    ("", "--xla_cpu_enable_concurrency_optimized_scheduler=false"),
    ("--xla_force_host_platform_device_count=4",
     "--xla_force_host_platform_device_count=4 --xla_cpu_enable_concurrency_optimized_scheduler=false"),
    ("--xla_cpu_enable_concurrency_optimized_scheduler=true", "--xla_cpu_enable_concurrency_optimized_scheduler=true"),
])
def test_cpu_scheduler_flag_is_added_unless_set(flags, expected):
  """Importing hrl_mjx turns XLA's CPU concurrency-optimised scheduler off (it let MJX's batched
  Cholesky kernels deadlock at 512+ envs on 2 cores), keeping other flags and a value the user chose."""
  from hrl_mjx import with_cpu_scheduler_flag

  assert with_cpu_scheduler_flag(flags) == expected
  env = dict(os.environ, XLA_FLAGS=flags)
  out = subprocess.run([sys.executable, "-c", "import os, hrl_mjx; print(os.environ['XLA_FLAGS'])"], env=env,
                       capture_output=True, text=True, check=True).stdout.strip()
  assert out == expected


def test_a_failed_metrics_rewrite_leaves_the_old_file_whole(tmp_path):
  """Resuming rewrites metrics.csv (rows after the checkpoint dropped, new columns added): a write that
  fails half-way must leave the file as it was, not truncated."""
  from hrl_mjx.train import rewrite_csv

  path = str(tmp_path / "metrics.csv")
  rewrite_csv(path, ["iteration", "episode_return"], [{"iteration": 1, "episode_return": 2.5}])
  before = open(path).read()
  assert before.splitlines() == ["iteration,episode_return", "1,2.5"]
  with pytest.raises(ValueError):  # the second row has a key outside the header: DictWriter raises mid-write
    rewrite_csv(path, ["iteration", "episode_return"], [{"iteration": 1, "episode_return": 3.0}, {"sps": 1.0}])
  assert open(path).read() == before


def _hold(run_dir):
  """A process that holds run_dir's lock until killed."""
  holder = subprocess.Popen([sys.executable, "-c", "import sys, time; from hrl_mjx.runs import RunLock; "
                             "RunLock(sys.argv[1]); print('held', flush=True); time.sleep(600)", str(run_dir)],
                            stdout=subprocess.PIPE, text=True)
  assert holder.stdout.readline().strip() == "held"
  return holder


def test_a_locked_run_dir_is_refused_and_a_dead_holders_lock_taken_over(trained, tmp_path):
  """A second training, resume or overwrite into a folder that a live training holds is refused with the holder's
  pid and host, the folder untouched; once the holder is killed (-9), the next training takes the lock over."""
  import socket

  run = tmp_path / "run"
  shutil.copytree(trained, run)
  holder = _hold(run)
  before = sorted(os.listdir(run)), open(run / "metrics.csv").read(), open(run / "config.yaml").read()
  try:
    for args in ([f"resume={run}"], [*TINY, f"run_dir={run}", "overwrite=true"]):
      proc = cli("hrl_mjx.train", *args, check=False)
      lines = [line for line in proc.stderr.splitlines() if line.strip()]
      assert proc.returncode == 2 and len(lines) == 1, proc.stderr[-2000:]
      assert f"is in use by pid {holder.pid} on {socket.gethostname()}" in lines[0], lines[0]
    assert (sorted(os.listdir(run)), open(run / "metrics.csv").read(), open(run / "config.yaml").read()) == before
  finally:
    holder.send_signal(signal.SIGKILL)
    holder.wait()
  fresh = tmp_path / "fresh"
  fresh.mkdir()
  dead = _hold(fresh)
  dead.send_signal(signal.SIGKILL)
  dead.wait()
  proc = train(fresh, 1, check=False)
  assert proc.returncode == 0, proc.stderr[-2000:]
  assert f"took over the lock of {fresh} from pid {dead.pid}" in proc.stderr
  assert not os.path.exists(fresh / ".lock") and os.path.isfile(fresh / "metrics.csv")  # released at the end
