"""Data parallelism over a device mesh: the envs are split over devices, parameters are replicated.

One mesh axis, "envs". The TrainState's runner (every field [B, ...]) is sharded along it and all
else is replicated; jit's automatic partitioning then runs each device's share of the rollout, and
the mean loss over a sharded minibatch averages the gradients across devices. Several hosts join
through `jax.distributed.initialize`: each process drives its local devices of one global mesh.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import itertools
from typing import Any, Callable

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from hrl_mjx.config import ConfigError, LaunchConfig, TrainConfig

AXIS = "envs"


def initialize(launch: LaunchConfig) -> None:
  """Join a multi-process run (a no-op for one process, or if already joined). Must come before
  anything else asks jax about its devices."""
  if launch.num_processes == 1 or jax.distributed.is_initialized():
    return
  # Cross-process collectives between CPU devices (tests, CPU clusters); GPUs use NCCL regardless.
  jax.config.update("jax_cpu_collectives_implementation", "gloo")
  jax.distributed.initialize(launch.coordinator_address, launch.num_processes, launch.process_id)


def select_devices(devices: int | None) -> list:
  """The mesh's devices: the first `devices` local devices of every process (None: all of them)."""
  local = jax.local_devices()
  if devices is not None and devices > len(local):
    raise ConfigError(f"devices={devices} is invalid: must be null or an integer in [1, {len(local)}] "
                      "(the local devices of this process)")
  per_process = len(local) if devices is None else devices
  by_process: dict[int, list] = {}
  for d in jax.devices():
    by_process.setdefault(d.process_index, []).append(d)
  return [d for p in sorted(by_process) for d in by_process[p][:per_process]]


def check_batch(cfg: TrainConfig, num_devices: int) -> None:
  """The batch must split evenly over the devices: the envs, and each PPO minibatch of both levels
  (the worker's is tau times the manager's, so the manager's is the one to check)."""
  if cfg.envs % num_devices:
    raise ConfigError(f"envs={cfg.envs} is invalid: must be divisible by the device count ({num_devices})")
  manager_minibatch = cfg.envs * cfg.windows_per_iter // cfg.num_minibatches
  if manager_minibatch % num_devices:
    raise ConfigError(
        f"num_minibatches={cfg.num_minibatches} is invalid: envs * windows_per_iter / num_minibatches "
        f"= {manager_minibatch} must be divisible by the device count ({num_devices})")


@dataclasses.dataclass(frozen=True)
class Placement:
  """Where a TrainState lives: the mesh, and a sharding per leaf (runner split, the rest replicated)."""

  mesh: Mesh
  state: Any  # a TrainState of NamedSharding
  replicated: NamedSharding


def make_placement(devices: list, abstract_state) -> Placement:
  """Shardings for a TrainState (e.g. jax.eval_shape of trainer.init) over a 1-D mesh of `devices`."""
  mesh = Mesh(np.asarray(devices), (AXIS,))
  split = NamedSharding(mesh, PartitionSpec(AXIS))
  replicated = NamedSharding(mesh, PartitionSpec())
  shardings = jax.tree.map(lambda _: replicated, abstract_state)
  shardings = shardings.replace(runner=jax.tree.map(lambda _: split, abstract_state.runner))
  return Placement(mesh, shardings, replicated)


def minibatch_sharder(placement: Placement) -> Callable:
  """For make_trainer: split the N/M axis of the [M, N/M, ...] minibatches over the mesh. Without it,
  jit keeps each shuffled minibatch whole on every device, and every device repeats the whole update."""
  sharding = NamedSharding(placement.mesh, PartitionSpec(None, AXIS))
  return lambda tree: jax.lax.with_sharding_constraint(tree, jax.tree.map(lambda _: sharding, tree))


@dataclasses.dataclass(frozen=True)
class DataParallel:
  """A trainer and its compiled entry points over the devices. With one device, placement is None
  and these are the plain single-device jit calls (the same program, so the compile cache hits)."""

  trainer: Any  # hrl_mjx.trainer.Trainer
  placement: Placement | None
  init: Callable  # key -> TrainState, already on its devices
  iteration: Callable  # TrainState -> (TrainState, metrics); donates its input


def data_parallel(make_trainer: Callable, devices: list) -> DataParallel:
  """`make_trainer(shard_minibatches)` builds the trainer (None: one device, the plain program)."""
  if len(devices) == 1 and jax.process_count() == 1:
    trainer = make_trainer(None)  # devices[0] is jax's default device
    return DataParallel(trainer, None, trainer.init, jax.jit(trainer.iteration, donate_argnums=0))
  plain_init = make_trainer(None).init
  placement = make_placement(devices, jax.eval_shape(plain_init, jax.random.PRNGKey(0)))
  trainer = make_trainer(minibatch_sharder(placement))

  def init(key):
    # The single-device init, then placed (JAX keys its cache on the device count: a process of another count
    # compiles its own).
    return place(jax.device_get(plain_init(key)), placement.state)

  iteration = jax.jit(trainer.iteration, in_shardings=(placement.state,),
                      out_shardings=(placement.state, placement.replicated), donate_argnums=0)
  return DataParallel(trainer, placement, init, _compile_then_meet(iteration) if multi_process() else iteration)


def _compile_then_meet(jitted):
  """The first call compiles, waits for every process to have compiled, then runs. Compile times
  differ between processes (only process 0 writes the compile cache), and a process that reaches
  a cross-process collective more than gloo's 30 s after the others fails the run."""
  compiled = []

  def call(*args):
    if not compiled:
      compiled.append(jitted.lower(*args).compile())
      barrier("compiled")
    return compiled[0](*args)
  return call


@contextlib.contextmanager
def local_devices_first():
  """Build the env in here. Given no device, mjx.put_model and mjx.make_data use jax.devices()[0],
  which on every process but 0 is another host's device; in here jax.devices() lists this
  process's devices first. (Remove once GraspEnv passes device=jax.local_devices()[0] itself.)"""
  if not multi_process():
    yield
    return
  devices = jax.devices

  def local_first(backend=None):
    listed = devices(backend)
    return sorted(listed, key=lambda d: d.process_index != jax.process_index())

  jax.devices = local_first
  try:
    yield
  finally:
    jax.devices = devices


# --- several processes: who writes, barriers, host <-> mesh (checkpoints) ------------------------


def multi_process() -> bool:
  return jax.process_count() > 1


def is_primary() -> bool:
  """Process 0: the one that writes the run folder."""
  return jax.process_index() == 0


def _identity(tree):
  return tree


@functools.lru_cache(maxsize=None)
def _replicate(mesh: Mesh):
  return jax.jit(_identity, out_shardings=NamedSharding(mesh, PartitionSpec()))


def _mesh_of(tree) -> Mesh:
  return next(x.sharding.mesh for x in jax.tree.leaves(tree) if isinstance(x.sharding, NamedSharding))


_barriers = itertools.count()


def barrier(name: str, timeout_s: int = 3600) -> None:
  """Wait until every process gets here. Through the coordinator, not a device collective: every
  host-side collective below begins with one, since gloo (CPU) gives a late process only 30 s.
  (jax has no public barrier of its coordinator; its own multi-process tests use this one.)"""
  if not multi_process():
    return
  from jax._src import distributed as jax_distributed
  jax_distributed.global_state.client.wait_at_barrier(f"hrl_mjx_{next(_barriers)}_{name}", timeout_s * 1000)


def fetch(tree) -> Any:
  """Every leaf's whole value as numpy, on every process (a collective in multi-process runs: each
  process must call it). Replicates the tree over the mesh on the way: as much device memory as the
  state on one device."""
  if not multi_process():
    return jax.device_get(tree)
  barrier("fetch")
  replicated = _replicate(_mesh_of(tree))(tree)
  return jax.tree.map(lambda x: np.asarray(x.addressable_data(0)), replicated)


def place(tree, shardings) -> Any:
  """Numpy values (the same on every process) onto global shardings; each process fills its shards."""
  def put(x, s):
    x = np.asarray(x)
    return jax.make_array_from_callback(x.shape, s, lambda index: x[index])
  return jax.tree.map(put, tree, shardings)


def broadcast(tree, from_primary: bool) -> Any:
  """Process 0's numpy tree on every process; the others pass a tree of the same shapes (a collective)."""
  if not multi_process():
    return tree
  from jax.experimental import multihost_utils
  barrier("broadcast")
  return multihost_utils.broadcast_one_to_all(tree, is_source=from_primary)


def any_process(flag: bool) -> bool:
  """True on every process if it is true on any of them (a collective in multi-process runs)."""
  if not multi_process():
    return bool(flag)
  from jax.experimental import multihost_utils
  barrier("any")
  return bool(np.any(multihost_utils.process_allgather(np.asarray(flag, np.int32))))


def replicas_differ(tree) -> str | None:
  """The path of the first replicated leaf whose copies differ between processes, else None (a
  collective in multi-process runs). jit trusts replicated values to agree and never checks them."""
  if not multi_process():
    return None
  from jax.experimental import multihost_utils
  barrier("replicas")
  leaves = [(p, x) for p, x in jax.tree_util.tree_leaves_with_path(tree) if x.is_fully_replicated]
  local = [np.asarray(x.addressable_data(0)) for _, x in leaves]
  stacked = multihost_utils.process_allgather(local)  # [processes, ...] per leaf
  for (path, _), x in zip(leaves, stacked):
    if not all(np.array_equal(x[0], x[p], equal_nan=True) for p in range(1, x.shape[0])):
      return jax.tree_util.keystr(path)
  return None
