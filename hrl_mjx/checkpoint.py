"""Orbax checkpoints of the whole TrainState: `latest` (every few iterations) and `best`."""

from __future__ import annotations

import math
import os

import absl.logging
import jax
import numpy as np
import orbax.checkpoint as ocp
from brax.training.types import UInt64

from hrl_mjx import distributed

absl.logging.set_verbosity(absl.logging.WARNING)  # orbax logs every save at INFO


class CheckpointError(RuntimeError):
  """A checkpoint folder that holds nothing loadable."""


def _drop_empty(tree):
  """Zero-size arrays (e.g. mjx.Data.act of a model without activations) become None: orbax
  refuses to write them, and restore takes them back from the template."""
  return jax.tree.map(lambda x: None if getattr(x, "size", 1) == 0 else x, tree)


def _numpy_tree(tree):
  """numpy leaves throughout: orbax refuses process-local jax arrays in a multi-process run. brax's
  UInt64 (the normaliser's counter) turns numpy back into jax arrays whenever it is rebuilt, so it
  is written as the dict {hi, lo}: the same names on disk, and it restores into a UInt64."""
  def host(x):
    return {"hi": np.asarray(x.hi), "lo": np.asarray(x.lo)} if isinstance(x, UInt64) else np.asarray(x)
  return jax.tree.map(host, tree, is_leaf=lambda x: isinstance(x, UInt64))


def _refill(like, restored):
  """A zero-size leaf dropped at save time comes back from the template: as a real (empty) array
  where the template is abstract (jax.eval_shape)."""
  if restored is not None:
    return restored
  return np.zeros(like.shape, like.dtype) if isinstance(like, jax.ShapeDtypeStruct) else like


def _placed_like(like, restored):
  """orbax hands back arrays committed to a device; where `like` (a fresh init state under plain jit)
  is uncommitted, so is the restored array. Else the first resumed iteration compiles another program
  (the persistent cache misses), and its uncommitted outputs make the second compile once more."""
  if isinstance(like, jax.Array) and isinstance(restored, jax.Array) and not getattr(like, "committed", True):
    return jax.device_put(np.asarray(restored))
  return restored


def _abstract(like):
  """The restore target: `like`'s shapes and dtypes, each on `like`'s device, or on this host's first device
  where `like` names none (a numpy leaf, or jax.eval_shape's abstract state). Else orbax places a leaf on the
  device its metadata records, and a checkpoint written on a GPU (cuda:0) would not load on a CPU."""
  here = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])

  def leaf(x):
    s = ocp.utils.to_shape_dtype_struct(x)
    if isinstance(s, jax.ShapeDtypeStruct) and s.sharding is None:
      return jax.ShapeDtypeStruct(s.shape, s.dtype, sharding=here)
    return s
  return jax.tree.map(leaf, _drop_empty(like))


def _spans_devices(tree) -> bool:
  return any(len(x.sharding.device_set) > 1 for x in jax.tree.leaves(tree) if isinstance(x, jax.Array))


def _restore_older(mgr, step, abstract, like):
  """Restore a checkpoint written before the state gained fields: what it holds, and the fields it predates
  as in `like` (a fresh state; zeros where `like` is abstract, as evaluate passes it). None where its tree
  is not a part of `abstract`'s: the same tree, or one that differs otherwise (the plain restore then names
  the mismatch), or no readable metadata (the plain restore reports the damage)."""
  try:
    meta = mgr.item_metadata(step).tree
  except Exception:
    return None
  have, want = ocp.tree.to_flat_dict(meta), ocp.tree.to_flat_dict(abstract)
  if not set(have) < set(want):
    return None
  target = ocp.tree.from_flat_dict({k: want[k] for k in have}, target=meta)
  restored = ocp.tree.to_flat_dict(mgr.restore(step, args=ocp.args.StandardRestore(target)))
  fresh = {k: _refill(v, None) for k, v in ocp.tree.to_flat_dict(_drop_empty(like)).items()}
  names = ", ".join(".".join(k) for k in sorted(set(want) - set(have)))
  absl.logging.warning("checkpoint %s/%s predates %s: those start from a fresh state", mgr.directory, step, names)
  return ocp.tree.from_flat_dict({k: restored[k] if k in restored else fresh[k] for k in want}, target=abstract)


class Checkpointer:
  """RUN_DIR/checkpoints/{latest,best}: one step kept in each, written synchronously.

  Synchronous writes keep the saved buffers safe from the donation of the next jitted iteration;
  orbax writes into a temporary folder and renames it, so an interrupted save leaves the previous
  checkpoint loadable.

  A state spread over several devices is saved as whole numpy arrays, so any device count can load
  it. In a multi-process run every process calls save and restore, but only process 0 touches the
  folder: save gathers the whole state to it, restore reads there and broadcasts to the others. So
  the folder need not be shared between hosts.
  """

  def __init__(self, run_dir: str, best_metric: str = "episode_return"):
    root = os.path.join(os.path.abspath(run_dir), "checkpoints")
    self.best_metric = best_metric
    self.primary = distributed.is_primary()
    self.latest = self.best = None
    self._best_value = -math.inf
    if not self.primary:
      return
    # Else orbax's managers would wait at barriers for processes that never call them.
    only_here = (ocp.options.MultiprocessingOptions(primary_host=0, active_processes={0})
                 if distributed.multi_process() else ocp.options.MultiprocessingOptions())
    # The handler named up front: else item_metadata (_restore_older) is None until the first save or restore.
    self.latest = ocp.CheckpointManager(
        os.path.join(root, "latest"), item_handlers=ocp.StandardCheckpointHandler(),
        options=ocp.CheckpointManagerOptions(max_to_keep=1, enable_async_checkpointing=False, create=True,
                                             multiprocessing_options=only_here))
    self.best = ocp.CheckpointManager(
        os.path.join(root, "best"), item_handlers=ocp.StandardCheckpointHandler(),
        options=ocp.CheckpointManagerOptions(
            max_to_keep=1, enable_async_checkpointing=False, create=True,
            best_fn=lambda m: m[best_metric], best_mode="max", multiprocessing_options=only_here))
    step = self.best.best_step()
    self._best_value = self.best.metrics(step)[best_metric] if step is not None else -math.inf

  def save(self, step: int, state, metrics: dict | None = None) -> None:
    if distributed.multi_process() or _spans_devices(state):
      # Whole numpy arrays: orbax would record a sharded array's devices, and the checkpoint would
      # then load only with a target on that topology. A collective: every process gets here.
      state = _numpy_tree(distributed.fetch(state))
    if self.primary:
      state = _drop_empty(state)
      self.latest.save(step, args=ocp.args.StandardSave(state), force=True)
      value = (metrics or {}).get(self.best_metric)
      if value is not None and math.isfinite(value) and value > self._best_value:
        self.best.save(step, args=ocp.args.StandardSave(state), metrics={self.best_metric: float(value)}, force=True)
        self._best_value = float(value)
    distributed.barrier("saved")  # the others wait for the write (a no-op for one process)

  def latest_step(self) -> int | None:
    return self.latest.latest_step()

  def restore(self, like, which: str = "latest"):
    """Restore into the structure and placement of `like` (a TrainState of the same config)."""
    if not distributed.multi_process():
      restored, step = self._restore(like, which)
      return jax.tree.map(_placed_like, like, restored), step
    host = jax.tree.map(lambda x: np.zeros(x.shape, x.dtype), like)
    restored, step, error = host, 0, None
    if self.primary:
      try:
        restored, step = self._restore(host, which)
      except CheckpointError as e:
        error = e
    if distributed.any_process(error is not None):  # every process stops, not only process 0
      raise error or CheckpointError("process 0 could not load the checkpoint (its error says why)")
    restored, step = distributed.broadcast((restored, np.asarray(step)), self.primary)
    return distributed.place(restored, jax.tree.map(lambda x: x.sharding, like)), int(step)

  def _restore(self, like, which: str):
    mgr = self.latest if which == "latest" else self.best
    step = mgr.latest_step() if which == "latest" else mgr.best_step()
    if step is None:
      raise CheckpointError(f"no {which} checkpoint under {mgr.directory}")
    abstract = _abstract(like)
    try:
      restored = _restore_older(mgr, step, abstract, like)
      if restored is None:
        restored = mgr.restore(step, args=ocp.args.StandardRestore(abstract))
      return jax.tree.map(_refill, like, restored, is_leaf=lambda x: x is None), step
    except Exception as e:  # orbax raises several types for truncated or foreign files
      first = str(e).strip().splitlines()[0][:200] if str(e).strip() else ""
      raise CheckpointError(f"checkpoint {mgr.directory}/{step} cannot be loaded ({type(e).__name__}: {first})") from e

  def close(self):
    if self.primary:
      self.latest.close()
      self.best.close()
