"""Training runs for test_distributed.py, each in a fresh process: jax must see its fake CPU devices
from the start (and a fresh process traces the same programs each time, so the compile cache hits).

    python tests/distributed_script.py devices OUT N NAME ITERS [resume] [key=value ...]
        one process with N CPU devices, training on all of them
    python tests/distributed_script.py hosts OUT RANK PORT NAME ITERS [key=value ...]
        process RANK of 2, with 2 CPU devices each, the coordinator of process 0 on 127.0.0.1:PORT

Each run trains test_cli's TINY config (and the key=value overrides) through hrl_mjx.train.run into
OUT/NAME, as the CLI would, and writes OUT/NAME.json (the metrics rows run() returned here, facts
the test asserts on) and OUT/NAME.npz (this process's own copy of the final parameters, optimiser
states and normaliser; in devices mode also OUT/NAME_start.npz, the same before training). In hosts mode NAME gets the rank appended, so each process has its own run
folder: only process 0's may appear on disk.
"""

import dataclasses
import json
import os
import sys

mode, out = sys.argv[1], sys.argv[2]
# One device is jax's default CPU platform, as in the CLI tests: the same compiled program.
os.environ["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={sys.argv[3] if mode == 'devices' else 2}"

import jax  # noqa: E402
import numpy as np  # noqa: E402

from cli_utils import STEPS_PER_ITER, TINY  # noqa: E402
from hrl_mjx import distributed  # noqa: E402
from hrl_mjx.train import compose, run  # noqa: E402


def learned(state):
  """What training changes: parameters, optimiser states, normaliser."""
  return (state.worker_params, state.manager_params, state.worker_opt, state.manager_opt, state.normalizer)


def local_copy(tree) -> list:
  """This process's copy of each (replicated) leaf."""
  return [np.asarray(x.addressable_data(0)) for x in jax.tree.leaves(tree)]


def watch_iterations() -> list:
  """Make run()'s iterations record the state they return (the last one is never donated), and
  save where a fresh run starts from as OUT/NAME_start.npz."""
  make = distributed.data_parallel
  states = []

  def watched(*args):
    dp = make(*args)

    def iteration(state):
      if mode == "devices" and int(state.iteration) == 0:
        np.savez(os.path.join(out, f"{name}_start.npz"), *local_copy(learned(state)))
      state, metrics = dp.iteration(state)
      states[:] = [state]
      return state, metrics
    return dataclasses.replace(dp, iteration=iteration)

  distributed.data_parallel = watched
  return states


def train(run_dir, iters, resume, *extra):
  cfg = compose([*TINY, f"total_steps={iters * STEPS_PER_ITER}", f"run_dir={run_dir}", *extra]
                + ([f"resume={run_dir}"] if resume else []))
  return run(cfg, run_dir=run_dir, progress=False)[1]


def spread(state) -> list:
  """How many devices the env state and the worker's parameters are each spread over."""
  return [sorted({len(x.sharding.device_set) for x in jax.tree.leaves(part)})
          for part in (state.runner, state.worker_params)]


def replicas_check(rank) -> dict:
  """replicas_differ on a replicated array whose copies agree, and on one whose copies do not (each
  process supplies its own value, which jit would trust to agree)."""
  from jax.sharding import Mesh, NamedSharding, PartitionSpec
  replicated = NamedSharding(Mesh(np.asarray(jax.devices()), ("envs",)), PartitionSpec())

  def array(value):
    return jax.make_array_from_single_device_arrays(
        (3,), replicated, [jax.device_put(np.full(3, value, np.float32), d) for d in jax.local_devices()])
  return {"agree": distributed.replicas_differ({"a": array(1.0)}),
          "disagree": distributed.replicas_differ({"a": array(1.0), "b": array(float(rank))})}


overrides = [a for a in sys.argv[3:] if "=" in a]
name = sys.argv[4] if mode == "devices" else sys.argv[5] + sys.argv[3]
states = watch_iterations()
if mode == "devices":
  devices, iters = sys.argv[3], int(sys.argv[5])
  rows = train(os.path.join(out, name), iters, "resume" in sys.argv[6:], f"devices={devices}", *overrides)
  facts = {"device_count": jax.device_count()}
else:
  from hrl_mjx.checkpoint import Checkpointer

  rank, port, iters = int(sys.argv[3]), sys.argv[4], int(sys.argv[6])
  run_dir = os.path.join(out, name)
  rows = train(run_dir, iters, False, "distributed.num_processes=2", f"distributed.process_id={rank}",
               f"distributed.coordinator_address=127.0.0.1:{port}", *overrides)
  # What resuming does: process 0 reads its checkpoint, the other process gets it broadcast.
  restored, step = Checkpointer(run_dir).restore(states[0])
  facts = {"process_count": jax.process_count(), "device_count": jax.device_count(),
           "replicas": replicas_check(rank), "restored_step": step,
           "restored_equal": all(np.array_equal(a, b) for a, b in
                                 zip(local_copy(learned(restored)), local_copy(learned(states[0]))))}
np.savez(os.path.join(out, f"{name}.npz"), *local_copy(learned(states[0])))
with open(os.path.join(out, f"{name}.json"), "w") as f:
  json.dump({"rows": rows, "spread": spread(states[0]), **facts}, f)
