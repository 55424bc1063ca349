"""Data parallelism on fake CPU devices: 1 device, 4 devices and 2 processes x 2 devices
train the same global batch to the same parameters and metrics, up to float reduction order.

The runs go through hrl_mjx.train.run in fresh processes (tests/distributed_script.py): this
session's jax already has its single CPU device. They differ only in the order of float sums, but
the physics amplifies that: the first iteration agrees closely, later ones drift by a few percent,
so later rows and the parameters are compared against how far training moved them.
"""

import json
import os
import socket
import subprocess
import sys

import numpy as np
import orbax.checkpoint as ocp
import pytest

from cli_utils import ROOT, read_csv

SCRIPT = os.path.join(ROOT, "tests", "distributed_script.py")
ITERS = 2
# On top of TINY: smaller steps, less drift; and the point mass of examples/ (a task of the user's own, an MJX scene
# that compiles in seconds), since what is tested is the sharding, the collectives and the run folder, not the arm.
SLOW = ["lr=1e-4", "manager_lr=1e-4", "task=point_mass:PointMassEnv"]
EXAMPLES = os.path.join(ROOT, "examples")
TIMING = {"sps", "wall_s"}


def script(*args):
  env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [EXAMPLES, os.environ.get("PYTHONPATH")])))
  return subprocess.Popen([sys.executable, SCRIPT, *map(str, args), *SLOW], cwd=ROOT, env=env,
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait(*procs, timeout=600):
  try:
    errs = [proc.communicate(timeout=timeout)[1] for proc in procs]
  except subprocess.TimeoutExpired:
    for proc in procs:
      proc.kill()
    raise
  for proc, err in zip(procs, errs):
    assert proc.returncode == 0, f"{' '.join(proc.args[2:])} exited {proc.returncode}:\n{err[-3000:]}"


def facts(out, name):
  with open(os.path.join(out, f"{name}.json")) as f:
    return json.load(f)


def final(out, name):
  """A process's own copy of the learned state at the end of its run."""
  with np.load(os.path.join(out, f"{name}.npz")) as z:
    return [z[f"arr_{i}"] for i in range(len(z.files))]


def checkpointed(run_dir):
  import jax
  tree = ocp.StandardCheckpointer().restore(os.path.join(run_dir, "checkpoints", "latest", str(ITERS), "default"))
  return [np.asarray(x) for x in jax.tree.leaves([tree[k] for k in ("worker_params", "manager_params", "worker_opt",
                                                                       "manager_opt", "normalizer")])]


def assert_rows_close(a, b, first_rtol, rtol):
  """Metrics rows (but timings) equal to first_rtol in the first iteration, to rtol after it."""
  assert [r["iteration"] for r in a] == [r["iteration"] for r in b] == [str(i) for i in range(1, ITERS + 1)]
  for i, (ra, rb) in enumerate(zip(a, b)):
    assert set(ra) == set(rb)
    for k in sorted(set(ra) - TIMING):
      np.testing.assert_allclose(float(rb[k]), float(ra[k]), rtol=first_rtol if i == 0 else rtol,
                                 atol=1e-4 if i == 0 else 1e-3, err_msg=f"iteration {i + 1}: {k}")


def assert_learned_close(start, a, b, fraction):
  """Each leaf of a and b differs by less than `fraction` of how far training moved it from start."""
  assert len(start) == len(a) == len(b) > 20
  for i, (s, x, y) in enumerate(zip(start, a, b)):
    moved = np.linalg.norm((x.astype(np.float64) - s).ravel())
    assert np.linalg.norm((x.astype(np.float64) - y).ravel()) <= fraction * moved + 1e-6, f"leaf {i}"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
  """The reference (the global batch on one device; one_start.npz: where every run starts from, the
  seed being the same), and 4 devices stopped after one iteration and resumed."""
  out = tmp_path_factory.mktemp("dist")
  wait(script("devices", out, 1, "one", ITERS))
  wait(script("devices", out, 4, "four", 1))
  wait(script("devices", out, 4, "four", ITERS, "resume"))
  return out


def test_four_devices_train_like_one(runs):
  one, four = facts(runs, "one"), facts(runs, "four")
  assert one["spread"] == [[1], [1]]
  assert four["device_count"] == 4 and four["spread"] == [[4], [4]]  # envs split, parameters on all 4
  assert_rows_close(read_csv(runs / "one" / "metrics.csv"), read_csv(runs / "four" / "metrics.csv"), 1e-2, 0.15)
  # Checkpoints are whole arrays: the 4-device one loads here, on 1 device, without a target.
  assert_learned_close(final(runs, "one_start"), checkpointed(runs / "one"), checkpointed(runs / "four"), 0.25)


def free_port():
  with socket.socket() as s:
    s.bind(("127.0.0.1", 0))
    return s.getsockname()[1]


@pytest.mark.skipif(os.environ.get("HRL_MJX_TEST_MULTIPROCESS") != "1",
                    reason="2 processes x 2 devices over loopback, about 2 min of compiling on 2 cores: "
                           "HRL_MJX_TEST_MULTIPROCESS=1 runs it")
def test_two_processes_train_like_one(runs):
  """2 processes x 2 devices over loopback: process 0 alone writes the run folder (metrics and the
  checkpoints gathered to it); a restore reads it there and broadcasts it to process 1."""
  port = free_port()
  wait(*[script("hosts", runs, rank, port, "hosts", ITERS) for rank in (0, 1)])
  first, second = facts(runs, "hosts0"), facts(runs, "hosts1")
  assert first["process_count"] == 2 and first["device_count"] == 4
  assert first["spread"] == second["spread"] == [[4], [4]]
  assert not (runs / "hosts1").exists()  # process 1's run folder: never written
  untimed = [[{k: v for k, v in r.items() if k not in TIMING} for r in f["rows"]] for f in (first, second)]
  assert untimed[0] == untimed[1] and len(untimed[0]) == ITERS  # both processes computed the same rows
  for a, b in zip(final(runs, "hosts0"), final(runs, "hosts1")):  # and hold the same state
    np.testing.assert_array_equal(a, b)
  assert first["restored_step"] == second["restored_step"] == ITERS
  assert first["restored_equal"] and second["restored_equal"]
  # run() checks at every checkpoint that the processes' copies agree; the check must catch a difference.
  assert first["replicas"] == second["replicas"] == {"agree": None, "disagree": "['b']"}
  # The same 4-way split as the 4-device run, only the collectives differ; and close to one device.
  hosts_rows = read_csv(runs / "hosts0" / "metrics.csv")
  assert_rows_close(read_csv(runs / "four" / "metrics.csv"), hosts_rows, 1e-3, 2e-2)
  assert_rows_close(read_csv(runs / "one" / "metrics.csv"), hosts_rows, 1e-2, 0.15)
  start = final(runs, "one_start")
  assert_learned_close(start, checkpointed(runs / "four"), checkpointed(runs / "hosts0"), 0.05)
  assert_learned_close(start, checkpointed(runs / "one"), checkpointed(runs / "hosts0"), 0.25)


@pytest.mark.parametrize("devices, args, key", [
    (1, ["devices=2"], "devices=2"),
    (4, ["envs=30"], "envs=30"),
    (4, ["envs=32", "algo.windows_per_iter=1", "algo.num_minibatches=16"], "num_minibatches=16"),
    (1, ["distributed.num_processes=2"], "distributed.coordinator_address"),
])
def test_bad_device_settings_one_line_exit_2_nothing_written(tmp_path, devices, args, key):
  env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}")
  proc = subprocess.run([sys.executable, "-m", "hrl_mjx.train", *args, f"run_dir={tmp_path / 'r'}"], cwd=ROOT,
                        capture_output=True, text=True, timeout=300, env=env)
  lines = [line for line in proc.stderr.splitlines() if line.strip()]
  assert proc.returncode == 2 and len(lines) == 1 and key in lines[0], proc.stderr[-2000:]
  assert not (tmp_path / "r").exists()
