"""Sharding the environment batch over devices.

Training states are pytrees whose environment-batch leaves carry the env axis
first (after the seed axis when seeds are vmapped). ``place`` puts those leaves
on a one-axis mesh ``("batch",)`` over all local devices and replicates the
rest (parameters, optimiser state, counters). Under ``jit``, XLA's SPMD
partitioner then runs each device's share of environments locally and inserts
the all-reduce that averages gradients, so the same program runs on one device
and on N. Algorithms keep their minibatch shuffles inside each device's share
(``shard_local_permutation``) so that no environment data crosses devices.

Multi-host: run the same command on every host with ``JAX_COORDINATOR_ADDRESS``
(``host:port`` of process 0), ``JAX_NUM_PROCESSES`` and ``JAX_PROCESS_ID`` set;
the entry points then call ``jax.distributed.initialize()`` before anything else
touches JAX, ``jax.devices()`` spans all hosts, and the host loop shards the
batch over every GPU of the job (``batch_mesh(global_devices=True)``). Under
SLURM or Open MPI, ``jax.distributed.initialize()`` reads the cluster's own
variables instead.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P

BATCH = "batch"


def batch_mesh(global_devices: bool = False) -> Mesh:
    devices = jax.devices() if global_devices else jax.local_devices()
    return Mesh(np.asarray(devices), (BATCH,))


def num_shards(mesh: Mesh | None = None) -> int:
    return (mesh or batch_mesh()).shape[BATCH]


def place(state, mesh: Mesh, batch_axes=None, seed_axis: bool = True):
    """Shard the env-batch leaves of ``state`` over ``mesh``; replicate everything else.

    ``batch_axes(state)`` returns a pytree of bools, true for leaves whose first
    (per-seed) axis is the env batch. Without it everything is replicated.
    """
    if batch_axes is None:
        is_batch = jax.tree.map(lambda _: False, state)
    else:
        # batch_axes sees the per-seed structure; strip the seed axis to evaluate it.
        per_seed = jax.tree.map(lambda x: x[0], state) if seed_axis else state
        is_batch = batch_axes(per_seed)
    lead = (None,) if seed_axis else ()

    def put(x, batched):
        if batched and x.ndim > len(lead) and x.shape[len(lead)] % mesh.shape[BATCH] == 0:
            spec = P(*lead, BATCH)
        else:
            spec = P()
        return jax.device_put(x, NamedSharding(mesh, spec))

    return jax.tree.map(put, state, is_batch)


def minibatch_indices(key, num_items: int, num_minibatches: int, shards: int):
    """Shuffled item indices split into minibatches, ``[num_minibatches, num_items // num_minibatches]``.

    Items (environments) are shuffled within each device's contiguous block and
    every minibatch takes an equal slice of every block, so under sharding each
    device feeds its own environments to every minibatch and no environment data
    crosses devices; only the gradients are all-reduced.
    """
    if num_items % (shards * num_minibatches):
        raise ValueError(
            f"num_envs={num_items} must be a multiple of devices x minibatches = {shards} x {num_minibatches}"
        )
    block = num_items // shards
    perms = jax.vmap(lambda k: jax.random.permutation(k, block))(jax.random.split(key, shards))
    perms = perms + block * jnp.arange(shards)[:, None]  # [shards, block], global indices
    per_mb = perms.reshape(shards, num_minibatches, block // num_minibatches).transpose(1, 0, 2)
    return per_mb.reshape(num_minibatches, -1)
