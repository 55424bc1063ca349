"""Orbax checkpoints of the whole TrainState: `latest` (every few iterations) and `best`."""

from __future__ import annotations

import math
import os

import absl.logging
import jax
import orbax.checkpoint as ocp

absl.logging.set_verbosity(absl.logging.WARNING)  # orbax logs every save at INFO


class CheckpointError(RuntimeError):
  """A checkpoint folder that holds nothing loadable."""


def _drop_empty(tree):
  """Zero-size arrays (e.g. mjx.Data.act of a model without activations) become None: orbax
  refuses to write them, and restore takes them back from the template."""
  return jax.tree.map(lambda x: None if getattr(x, "size", 1) == 0 else x, tree)


class Checkpointer:
  """RUN_DIR/checkpoints/{latest,best}: one step kept in each, written synchronously.

  Synchronous writes keep the saved buffers safe from the donation of the next jitted iteration;
  orbax writes into a temporary folder and renames it, so an interrupted save leaves the previous
  checkpoint loadable.
  """

  def __init__(self, run_dir: str, best_metric: str = "episode_return"):
    root = os.path.join(os.path.abspath(run_dir), "checkpoints")
    self.best_metric = best_metric
    self.latest = ocp.CheckpointManager(
        os.path.join(root, "latest"),
        options=ocp.CheckpointManagerOptions(max_to_keep=1, enable_async_checkpointing=False, create=True))
    self.best = ocp.CheckpointManager(
        os.path.join(root, "best"),
        options=ocp.CheckpointManagerOptions(
            max_to_keep=1, enable_async_checkpointing=False, create=True,
            best_fn=lambda m: m[best_metric], best_mode="max"))
    step = self.best.best_step()
    self._best_value = self.best.metrics(step)[best_metric] if step is not None else -math.inf

  def save(self, step: int, state, metrics: dict | None = None) -> None:
    state = _drop_empty(state)
    self.latest.save(step, args=ocp.args.StandardSave(state), force=True)
    value = (metrics or {}).get(self.best_metric)
    if value is not None and math.isfinite(value) and value > self._best_value:
      self.best.save(step, args=ocp.args.StandardSave(state), metrics={self.best_metric: float(value)}, force=True)
      self._best_value = float(value)

  def latest_step(self) -> int | None:
    return self.latest.latest_step()

  def restore(self, like, which: str = "latest"):
    """Restore into the structure of `like` (a TrainState of the same config)."""
    mgr = self.latest if which == "latest" else self.best
    step = mgr.latest_step() if which == "latest" else mgr.best_step()
    if step is None:
      raise CheckpointError(f"no {which} checkpoint under {mgr.directory}")
    abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, _drop_empty(like))
    try:
      restored = mgr.restore(step, args=ocp.args.StandardRestore(abstract))
      return jax.tree.map(lambda empty, r: empty if r is None else r, like, restored,
                          is_leaf=lambda x: x is None), step
    except Exception as e:  # orbax raises several types for truncated or foreign files
      first = str(e).strip().splitlines()[0][:200] if str(e).strip() else ""
      raise CheckpointError(f"checkpoint {mgr.directory}/{step} cannot be loaded ({type(e).__name__}: {first})") from e

  def close(self):
    self.latest.close()
    self.best.close()
