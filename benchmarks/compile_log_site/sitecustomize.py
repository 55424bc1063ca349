"""JAX's compile log of every Python process started with this folder on PYTHONPATH and HRL_MJX_COMPILE_LOG set:
pytest's workers, the CLI subprocesses of the tests, the notebooks' kernels. Each process appends one line per
JAX log record (time, pid, $PYTEST_CURRENT_TEST, message) to the file HRL_MJX_COMPILE_LOG names;
benchmarks/compile_log.py sums it per test. Without HRL_MJX_COMPILE_LOG it does nothing."""

import logging
import os
import time

_PATH = os.environ.get("HRL_MJX_COMPILE_LOG")


class _Lines(logging.Handler):
  def emit(self, record):
    try:
      line = record.getMessage().splitlines()[0][:300]
      with open(_PATH, "a") as f:
        f.write(f"{time.time():.1f}\t{os.getpid()}\t{os.environ.get('PYTEST_CURRENT_TEST', '-')}\t{line}\n")
    except Exception:  # never break the process it watches
      pass


if _PATH:
  os.environ["JAX_LOG_COMPILES"] = "1"  # jax logs each trace, lowering, compile and cache hit at WARNING
  _handler = _Lines(level=logging.WARNING)
  for _name in ("jax._src.dispatch", "jax._src.interpreters.pxla", "jax._src.compiler", "jax._src.pjit",
                "jax._src.compilation_cache"):
    logging.getLogger(_name).addHandler(_handler)
