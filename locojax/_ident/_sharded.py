r"""The PO-MOESP Gram of experiments spread over devices, summed with ``psum``.

Grams of experiments add (eq. 12-15), so a data set too large for one device is split by
experiment: each device holds its experiments, zero-padded to one length bucket, and
adds their Grams (``hankel_gram_padded``, one at a time in a ``fori_loop``); one
``psum`` over the mesh axis ``"batch"`` gives the (2s q, 2s q) total on every device.
Only that matrix leaves the devices; the factorisation (steps 2-5) is the host one.
"""

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from ._hankel import bucket_length, hankel_gram_padded


def _mesh(devices) -> Mesh:
    if isinstance(devices, Mesh):
        if devices.axis_names != ("batch",):
            raise ValueError(f"devices: a Mesh must have the one axis ('batch',), got {devices.axis_names}")
        return devices
    devs = jax.devices() if devices is None else list(devices)
    if not devs:
        raise ValueError("devices must name at least one device (or be None: every device)")
    return Mesh(np.asarray(devs), ("batch",))


@eqx.filter_jit
def _gram_psum(w, lengths, s: int, mesh: Mesh):
    def local(w, lengths):
        def add(k, G):
            return G + hankel_gram_padded(w[k], lengths[k], s)

        width = 2 * s * w.shape[2]
        G = jax.lax.fori_loop(0, w.shape[0], add, jnp.zeros((width, width), w.dtype))
        return jax.lax.psum(G, "batch")

    # the zero initial Gram is replicated, the experiments not: the varying-axis check is off
    return jax.shard_map(local, mesh=mesh, in_specs=(P("batch"), P("batch")), out_specs=P(), check_vma=False)(
        w, lengths
    )


def sharded_hankel_gram(ws: Sequence, s: int, devices: Sequence[jax.Device] | Mesh | None = None) -> np.ndarray:
    r"""G = sum_k H_k H_k^T over experiments ``ws`` (each (T_k, q)), computed on ``devices``.

    The experiments are zero-padded to the bucket length of the longest (`bucket_length`),
    their count to a multiple of the device count (empty experiments of length 0 add
    nothing) and sharded along a one-axis ``Mesh`` named ``"batch"`` (default: every
    device, ``jax.devices()``); each device sums its experiments' Grams and ``psum`` adds
    the devices'. Rows ordered (block, channel), as `hankel_gram_host`. Float64
    throughout. Returns the Gram as a numpy array (every device holds the same sum).

    In a ``jax.distributed`` run (CPU hosts need
    ``jax.config.update("jax_cpu_collectives_implementation", "gloo")``), every process
    calls it with its own experiments, which stay on its own devices, and every process
    gets the Gram of all of them; the mesh must then span every process's devices.
    """
    mesh = _mesh(devices)
    ws = [np.asarray(w, np.float64) for w in ws]
    multi = jax.process_count() > 1
    if not ws and not multi:
        raise ValueError("sharded_hankel_gram: needs at least one experiment")
    q = ws[0].shape[1] if ws else 0
    if any(w.ndim != 2 or w.shape[1] != q for w in ws):
        raise ValueError("sharded_hankel_gram: every experiment must be a (time, q) array with the same q")
    if any(w.shape[0] < 2 * s for w in ws):
        raise ValueError(f"sharded_hankel_gram: every experiment needs at least 2s = {2 * s} samples")
    count, longest = len(ws), max((w.shape[0] for w in ws), default=0)
    if multi:  # every process pads to the same shapes
        from jax.experimental import multihost_utils

        agreed = np.asarray(multihost_utils.process_allgather(np.array([count, longest, q])))
        count, longest, q = int(agreed[:, 0].max()), int(agreed[:, 1].max()), int(agreed[:, 2].max())
    local_devices = [d for d in mesh.devices.flat if d.process_index == jax.process_index()]
    K = count + (-count % len(local_devices))
    Tp = bucket_length(longest)
    stacked = np.zeros((K, Tp, q))
    lengths = np.zeros(K, np.int32)
    for k, w in enumerate(ws):
        stacked[k, : w.shape[0]] = w
        lengths[k] = w.shape[0]
    with jax.enable_x64(True):
        sharding = NamedSharding(mesh, P("batch"))
        if multi:
            w = jax.make_array_from_process_local_data(sharding, stacked)
            n = jax.make_array_from_process_local_data(sharding, lengths)
        else:
            w, n = jax.device_put(stacked, sharding), jax.device_put(lengths, sharding)
        G = _gram_psum(w, n, int(s), mesh)
        return np.asarray(G.addressable_data(0))
