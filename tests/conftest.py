"""Shared fixtures: one GraspEnv and one set of jitted, vmapped functions for the whole session.

MJX compiles slowly on CPU, so the tests reuse these compiled functions and JAX's persistent
compilation cache (also across the CLI subprocess tests, which read HRL_MJX_JAX_CACHE).
"""

import os

# Exported so that the CLI subprocesses share the cache with this process.
os.environ.setdefault("HRL_MJX_JAX_CACHE", os.path.expanduser("~/.cache/hrl_mjx/jax"))

import jax  # noqa: E402
import pytest  # noqa: E402

from hrl_mjx.train import enable_compilation_cache  # noqa: E402

enable_compilation_cache()

from hrl_mjx.envs import GraspEnv  # noqa: E402

BATCH = 8  # envs in the shared batched functions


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
def trained(tmp_path_factory):
  """A tiny CLI training run shared by the CLI and reliability tests (read-only for them, but test_resume_continues_from_latest adds 2 iterations)."""
  from cli_utils import ITERS, train

  run_dir = str(tmp_path_factory.mktemp("cli") / "run")
  train(run_dir, ITERS)
  return run_dir
