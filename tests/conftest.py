"""Shared fixtures: one GraspEnv and one set of jitted, vmapped functions for the whole session.

MJX compiles slowly on CPU, so the tests reuse these compiled functions and JAX's persistent
compilation cache (also across the CLI subprocess tests, which read HRL_MJX_JAX_CACHE).
"""

import os

# Exported so that the CLI subprocesses share the cache with this process.
os.environ.setdefault("HRL_MJX_JAX_CACHE", os.path.expanduser("~/.cache/hrl_mjx/jax"))

import jax  # noqa: E402
import pytest  # noqa: E402

from hrl_mjx.cli import enable_compilation_cache  # noqa: E402

enable_compilation_cache()

from hrl_mjx.tasks.grasp import GraspEnv  # noqa: E402

BATCH = 8  # envs in the shared batched functions

# The order pytest-xdist hands the files out in (addopts: --dist loadfile --no-loadscope-reorder), longest first
# so that the two workers end together; the first worker starts on test_cli, whose `trained` run compiles the
# tests' TINY iteration, while the second starts on test_env, which needs none of it. The files after them
# train TINY too (throughput --quick, the notebooks, the 1-device distributed run) and find it in the
# persistent cache. Files not named here (short ones) go last, in pytest's order.
FILE_ORDER = ["test_cli.py", "test_env.py", "test_tasks.py", "test_reproducible.py", "test_benchmarks.py", "test_install.py",
              "test_notebooks.py", "test_reliability.py", "test_distributed.py", "test_render.py", "test_rollout.py",
              "test_skills.py"]


def pytest_collection_modifyitems(items):
  rank = {name: i for i, name in enumerate(FILE_ORDER)}
  items.sort(key=lambda item: rank.get(item.path.name, len(FILE_ORDER)))  # stable: a file's tests keep their order


@pytest.fixture(scope="session")
def env():
  return GraspEnv()


@pytest.fixture(scope="session")
def batch_reset(env):
  return jax.jit(lambda key: jax.vmap(env.reset)(jax.random.split(key, BATCH)))


@pytest.fixture(scope="session")
def batch_step(env):
  return jax.jit(jax.vmap(env.step))


@pytest.fixture(scope="session")
def trained(tmp_path_factory, worker_id):
  """A tiny CLI training run shared, read-only, by the CLI, reliability, render, rollout and skills tests (a test
  that writes into a run copies it first). Trained once per session, not once per worker (40 iterations that
  compile and run for minutes on 2 cores): pytest-xdist's workers share the parent of their temporary folders,
  and the first worker to ask trains it there under a lock while the others wait."""
  import fcntl
  import shutil

  from cli_utils import ITERS, train

  base = tmp_path_factory.getbasetemp()
  root = base if worker_id == "master" else base.parent
  run_dir, done = root / "trained" / "run", root / "trained" / "done"
  with open(root / "trained.lock", "w") as lock:
    fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes, also if training fails
    if not done.exists():
      shutil.rmtree(run_dir, ignore_errors=True)  # a worker's failed try: train it again
      train(str(run_dir), ITERS)
      done.touch()
  return str(run_dir)
