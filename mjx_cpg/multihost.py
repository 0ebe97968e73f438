"""Several processes (one per host) running one evolve under `jax.distributed`.

Every process runs the same GA on the same replicated state (the population is sharded only
inside the batched walk, see population.py), so all of them reach the same decisions. Only
process 0 touches the run folder: it reads what a resume needs and hands it to the others
(`share`, `broadcast`), and it alone writes. With one process `share` just calls and
`broadcast` returns its argument, so single-host runs pay nothing for this.
"""

from __future__ import annotations

import json
import os

import jax
import jax.numpy as jnp
import numpy as np

from mjx_cpg import cli


def initialize(coordinator: str | None, num_processes: int | None,
               process_id: int | None) -> None:
    """`jax.distributed.initialize`; arguments left out are found from the environment (SLURM,
    Open MPI, or JAX_COORDINATOR_ADDRESS)."""
    address = coordinator or os.environ.get("JAX_COORDINATOR_ADDRESS")
    host, _, port = (address or "").rpartition(":")
    if address is not None and not (host and port.isdigit()):
        raise cli.UserError(f"--distributed: coordinator address {address!r} is not HOST:PORT")
    try:
        jax.distributed.initialize(coordinator_address=coordinator, num_processes=num_processes,
                                   process_id=process_id)
    except (ValueError, RuntimeError, TypeError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise cli.UserError(f"--distributed: jax.distributed.initialize failed: {first} (give "
                            "--coordinator HOST:PORT, --num-processes and --process-id, or run "
                            "under SLURM / Open MPI)") from None


def is_primary() -> bool:
    return jax.process_index() == 0


def share(fn):
    """fn() on process 0 only; every process returns its JSON-able result, or raises its
    refusal as a UserError (so all processes stop with the same line)."""
    if jax.process_count() == 1:
        return fn()
    from jax.experimental import multihost_utils

    payload = b""
    if is_primary():
        try:
            payload = json.dumps({"ok": fn()}).encode()
        except cli.UserError as e:  # a TableError too
            payload = json.dumps({"error": str(e)}).encode()
    n = int(multihost_utils.broadcast_one_to_all(np.int32(len(payload))))
    buf = np.zeros(n, np.uint8)
    if is_primary():
        buf[:] = np.frombuffer(payload, np.uint8)
    got = json.loads(bytes(np.asarray(multihost_utils.broadcast_one_to_all(buf))))
    if "error" in got:
        raise cli.UserError(got["error"])
    return got["ok"]


def broadcast(tree):
    """Process 0's values of a pytree of arrays, on every process (others pass any values of
    the same shapes)."""
    if jax.process_count() == 1:
        return tree
    from jax.experimental import multihost_utils

    return multihost_utils.broadcast_one_to_all(tree)


def replicate(tree, sharding):
    """Every leaf of a pytree as one global array replicated over `sharding` (a mesh that may
    span hosts; each process gives the same values). PRNG keys keep their type."""
    def one(x):
        if isinstance(x, jax.Array) and x.sharding == sharding:
            return x
        if jax.dtypes.issubdtype(jnp.result_type(x), jax.dtypes.prng_key):
            return jax.random.wrap_key_data(one(jax.random.key_data(x)),
                                            impl=jax.random.key_impl(x))
        if jax.process_count() == 1:
            return jax.device_put(x, sharding)
        return jax.make_array_from_process_local_data(sharding, np.asarray(x))

    return jax.tree.map(one, tree)
