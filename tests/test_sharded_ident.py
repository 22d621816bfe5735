"""The PO-MOESP Gram of experiments spread over devices (psum) against the host Gram.

Two devices run in a subprocess with forced host devices: a process's device count is
fixed when JAX starts.
"""

import os
import socket
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

from locojax import po_moesp, sharded_hankel_gram
from locojax._ident._hankel import hankel_gram_host


def _experiments(seed=0, lengths=(300, 257, 410)):
    rng = np.random.default_rng(seed)
    A = np.array([[0.9, 0.2], [-0.2, 0.9]])
    B, C, D = rng.standard_normal((2, 1)), rng.standard_normal((2, 2)), rng.standard_normal((2, 1))
    us, ys = [], []
    for T in lengths:
        u = rng.standard_normal((T, 1))
        x, y = np.zeros(2), np.empty((T, 2))
        for t in range(T):
            y[t] = C @ x + D @ u[t]
            x = A @ x + B @ u[t]
        us.append(u)
        ys.append(y + 1e-3 * rng.standard_normal(y.shape))
    return us, ys


@pytest.mark.user_input
def test_one_device_equals_host_gram():
    us, ys = _experiments()
    ws = [np.concatenate([u, y], axis=1) for u, y in zip(us, ys)]
    G = sharded_hankel_gram(ws, 4)
    ref = sum(hankel_gram_host(w, 4) for w in ws)
    np.testing.assert_allclose(G, ref, rtol=0, atol=1e-10 * np.abs(ref).max())
    with pytest.raises(ValueError, match="at least 2s"):
        sharded_hankel_gram([ws[0][:5]], 4)


_TWO_DEVICES = """
import sys, jax, numpy as np
jax.config.update("jax_enable_x64", True)
sys.path.insert(0, "tests")
from test_sharded_ident import _experiments
from locojax import po_moesp, sharded_hankel_gram
from locojax._ident._hankel import hankel_gram_host
assert len(jax.devices()) == 2
us, ys = _experiments()
ws = [np.concatenate([u, y], axis=1) for u, y in zip(us, ys)]  # 3 experiments: one padding slot
G2 = sharded_hankel_gram(ws, 4)
G1 = sharded_hankel_gram(ws, 4, devices=jax.devices()[:1])
ref = sum(hankel_gram_host(w, 4) for w in ws)
scale = np.abs(ref).max()
assert np.abs(G2 - ref).max() <= 1e-6 * scale and np.abs(G2 - G1).max() <= 1e-6 * scale
host = po_moesp(us, ys, order=2, horizon=4)
dev = po_moesp(us, ys, order=2, horizon=4, devices=jax.devices())
def markov(m, k=8):
    A, B, C, D = (np.asarray(x) for x in (m.A, m.B, m.C, m.D))
    out, P = [D], B
    for _ in range(k):
        out.append(C @ P); P = A @ P
    return np.stack(out)
assert np.abs(markov(host.model) - markov(dev.model)).max() <= 1e-6
assert np.abs(np.sort_complex(np.linalg.eigvals(np.asarray(host.model.A))) - np.sort_complex(np.linalg.eigvals(np.asarray(dev.model.A)))).max() <= 1e-6
print("OK")
"""


def test_two_forced_devices_equal_one():
    env = dict(os.environ, PYTHONPATH=str(REPO),
               XLA_FLAGS="--xla_force_host_platform_device_count=2 --xla_cpu_multi_thread_eigen=false")
    p = subprocess.run([sys.executable, "-c", _TWO_DEVICES], cwd=REPO, env=env, capture_output=True, text=True, check=False,
                       timeout=120)
    assert p.returncode == 0 and "OK" in p.stdout, (p.stdout + p.stderr)[-3000:]


@pytest.mark.user_input
def test_devices_needs_concrete_data():
    import jax

    us, ys = _experiments(lengths=(200,))
    with pytest.raises(ValueError, match="devices= needs concrete data"):
        jax.jit(lambda u, y: po_moesp(u, y, order=2, horizon=4, devices=jax.devices()).model.A)(us[0], ys[0])


_TWO_PROCESSES = """
import sys, jax, numpy as np
jax.config.update("jax_enable_x64", True)
jax.config.update("jax_cpu_collectives_implementation", "gloo")
port, pid = sys.argv[1], int(sys.argv[2])
jax.distributed.initialize(coordinator_address=f"localhost:{port}", num_processes=2, process_id=pid)
sys.path.insert(0, "tests")
from test_sharded_ident import _experiments
from locojax import sharded_hankel_gram
from locojax._ident._hankel import hankel_gram_host
ws = [np.concatenate([u, y], axis=1) for u, y in zip(*_experiments())]
G = sharded_hankel_gram(ws[pid::2], 4)  # process 0: experiments 0, 2; process 1: experiment 1
ref = sum(hankel_gram_host(w, 4) for w in ws)
assert np.abs(G - ref).max() <= 1e-6 * np.abs(ref).max()
print("OK", pid)
"""


def test_two_processes_sum_their_experiments():
    with socket.socket() as sock:
        sock.bind(("localhost", 0))
        port = sock.getsockname()[1]
    env = dict(os.environ, PYTHONPATH=str(REPO), XLA_FLAGS="--xla_cpu_multi_thread_eigen=false")
    procs = [subprocess.Popen([sys.executable, "-c", _TWO_PROCESSES, str(port), str(i)], cwd=REPO, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) for i in range(2)]
    outs = [p.communicate(timeout=120)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs) and all(f"OK {i}" in o for i, o in enumerate(outs)), \
        "\n".join(o[-2000:] for o in outs)
