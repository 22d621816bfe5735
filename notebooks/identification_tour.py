# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # A tour of identification in `locojax`
#
# A known linear system generates data; `locojax` identifies it back and we check each
# step against the truth:
#
# 1. PO-MOESP's singular values and the choice of the model order (method.md eq. 5-9);
# 2. several experiments at once (multi-experiment PO-MOESP);
# 3. stability: `stable_lstsq` solves the shift equation (eq. 10) under a bound on the
#    spectral radius and returns a Lyapunov certificate;
# 4. refinement of the simulation error (`refine`, Levenberg-Marquardt);
# 5. simulated against true outputs on data the fit never saw.
#
# Identified models are unique only up to a change of state basis, so models are compared
# by eigenvalues and simulated outputs, never by raw matrix entries. Signals are
# time-major, `(time, channels)`. Set `LOCOJAX_FAST=1` for a quick run (shorter records;
# what the test suite does).

# %%
import os

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

import locojax
from locojax.metrics import vaf

FAST = os.environ.get("LOCOJAX_FAST", "0") == "1"
N = 600 if FAST else 3000  # samples per experiment
key = jax.random.PRNGKey(0)

# %% [markdown]
# ## A known system
#
# Order 4, two inputs, two outputs: two lightly damped modes, with poles at
# `0.95 exp(+-0.3i)` and `0.85 exp(+-1.1i)`, written in modal (real block) form.

# %%
def modal_block(r, w):
    return r * np.array([[np.cos(w), -np.sin(w)], [np.sin(w), np.cos(w)]])


A = np.zeros((4, 4))
A[:2, :2], A[2:, 2:] = modal_block(0.95, 0.3), modal_block(0.85, 1.1)
B = np.array([[1.0, 0.0], [0.5, 0.3], [0.0, 1.0], [-0.4, 0.8]])
C = np.array([[1.0, 0.0, 0.6, 0.0], [0.0, 0.8, 0.0, 1.0]])
D = np.array([[0.1, 0.0], [0.0, 0.05]])
true = locojax.StateSpace(jnp.asarray(A), jnp.asarray(B), jnp.asarray(C), jnp.asarray(D))
true_poles = np.linalg.eigvals(A)
print("true poles:", np.round(np.sort_complex(true_poles), 4))

# %% [markdown]
# Three experiments with white-noise inputs and white measurement noise on the outputs
# (30 % of each output's RMS), plus a fourth experiment for validation.

# %%
def experiment(k):
    ku, kn = jax.random.split(k)
    u = jax.random.normal(ku, (N, 2))
    y = locojax.simulate(true, u)
    noise = 0.3 * jax.random.normal(kn, (N, 2)) * jnp.std(y, axis=0, keepdims=True)
    return u, y + noise, y


keys = jax.random.split(key, 4)
data = [experiment(k) for k in keys]
us, ys = [d[0] for d in data[:3]], [d[1] for d in data[:3]]
u_val, _, y_val = data[3]
print(f"{len(us)} experiments of {N} samples, validation {u_val.shape[0]} samples")

# %% [markdown]
# ## PO-MOESP: singular values and the order
#
# The singular values of the projected block-Hankel matrix (horizon `s` = 10 block rows)
# show the order as the largest gap: four values stand out, the rest are noise.
# `po_moesp(order=None)` picks the largest gap in log singular values (eq. 9).

# %%
auto = locojax.po_moesp(us, ys, order=None, horizon=10)
sv = np.asarray(auto.singular_values)
print("singular values:", np.round(sv, 3))
print("order chosen from the largest gap:", auto.order)

fig, ax = plt.subplots(figsize=(6, 3.2))
ax.semilogy(np.arange(1, len(sv) + 1), sv, "o-", color="tab:blue")
ax.set_xticks(np.arange(1, len(sv) + 1, 2))
ax.axvline(auto.order + 0.5, color="tab:red", ls="--", label=f"largest gap: order {auto.order}")
ax.set_xlabel("index i")
ax.set_ylabel("singular value sigma_i")
ax.set_title("PO-MOESP singular values (3 experiments)")
ax.legend()
fig.tight_layout()
fig.savefig("identification_tour_singular_values.png", dpi=80)

# %% [markdown]
# ## One experiment or three
#
# Multi-experiment PO-MOESP stacks the experiments' correlations (no padding, no
# concatenation artefacts at the joins). With three experiments the poles come closer to
# the true ones than with one.

# %%
def pole_error(model):
    est = np.sort_complex(np.linalg.eigvals(np.asarray(model.A)))
    return float(np.max(np.abs(est - np.sort_complex(true_poles))))


one = locojax.po_moesp(us[0], ys[0], order=4, horizon=10)
three = locojax.po_moesp(us, ys, order=4, horizon=10)
print(f"max pole error, one experiment:    {pole_error(one.model):.4f}")
print(f"max pole error, three experiments: {pole_error(three.model):.4f}")

# %% [markdown]
# ## Stability with a certificate
#
# `stable_lstsq(X, Y, r)` solves `min ||X A - Y||` subject to `rho(A) <= r` and returns
# `P`, a Lyapunov certificate: `P > 0` and `r^2 P - A P A^T > 0` prove the bound. Here a
# short, noisy state record of a nearly marginal system (`rho = 0.995`) makes the plain
# least-squares estimate unstable; the constrained one keeps `rho <= 0.98`.

# %%
rng = np.random.default_rng(1)
A_marginal = np.zeros((4, 4))
A_marginal[:2, :2], A_marginal[2:, 2:] = modal_block(0.995, 0.2), modal_block(0.9, 0.9)
x = np.zeros((60, 4))
x[0] = rng.normal(size=4)
for t in range(59):
    x[t + 1] = x[t] @ A_marginal.T + 0.3 * rng.normal(size=4)
X, Y = x[:-1], x[1:] + 0.3 * rng.normal(size=(59, 4))  # X A ~ Y with A = A_marginal^T
res = locojax.stable_lstsq(X, Y, max_radius=0.98)
A_ls = np.linalg.lstsq(X, Y, rcond=None)[0]
P, A_s = np.asarray(res.P), np.asarray(res.A)
print(f"rho(A_ls) = {np.max(np.abs(np.linalg.eigvals(A_ls))):.4f}, rho(A_stable) = {np.max(np.abs(np.linalg.eigvals(A_s))):.4f}")
print(f"residual {float(res.residual):.4f} vs unconstrained {float(res.residual_ls):.4f}; certified: {bool(res.certified)}")
print("eig(P)                 >", np.round(np.linalg.eigvalsh(P).min(), 6))
print("eig(r^2 P - A P A^T)   >", np.round(np.linalg.eigvalsh(0.98**2 * P - A_s @ P @ A_s.T).min(), 6))

fig, ax = plt.subplots(figsize=(4.2, 4.2))
circle = np.exp(1j * np.linspace(0, 2 * np.pi, 200))
ax.plot(circle.real, circle.imag, color="0.6", lw=1, label="unit circle")
ax.plot(0.98 * circle.real, 0.98 * circle.imag, color="tab:red", lw=1, ls="--", label="bound r = 0.98")
for M, style, label in ((A_marginal.T, "k+", "true"), (A_ls, "o", "least squares"), (A_s, "x", "stable_lstsq")):
    ev = np.linalg.eigvals(M)
    ax.plot(ev.real, ev.imag, style, ms=8, mfc="none", label=label)
ax.set_aspect("equal")
ax.set_xlim(-1.1, 1.1)
ax.set_ylim(-1.1, 1.1)
ax.set_title("eigenvalues of A")
ax.legend(fontsize=7, loc="lower left")
fig.tight_layout()
fig.savefig("identification_tour_stability.png", dpi=80)

# %% [markdown]
# `po_moesp(..., stable=True)` uses the same solver on its own shift equation (eq. 10)
# whenever the estimate would exceed the bound.

# %% [markdown]
# ## Refinement
#
# PO-MOESP uses past outputs as instruments, so it is unbiased only when the output
# noise is white. Give the same inputs coloured noise (first-order low-pass, pole 0.9,
# again 30 % of the RMS) and its poles move off; `refine` then minimises the simulation
# error of the model on the same data (Levenberg-Marquardt, keeping `rho(A) <= 0.999`),
# which the noise's colour does not bias. The loss is the normalised mean squared
# simulation error (like summed `1 - VAF`).

# %%
def coloured(y, k):
    e = np.asarray(jax.random.normal(k, y.shape))
    c = np.zeros_like(e)
    for t in range(1, len(e)):
        c[t] = 0.9 * c[t - 1] + e[t]
    return y + 0.3 * c * np.asarray(y).std(axis=0) / c.std(axis=0)


ckeys = jax.random.split(jax.random.PRNGKey(1), 4)
ys_c = [coloured(d[2], k) for d, k in zip(data[:3], ckeys)]
y_val_c = coloured(y_val, ckeys[3])
start = locojax.po_moesp(us, ys_c, order=4, horizon=10, stable=True)
ref = locojax.refine(start.model, us, ys_c, start.x0, max_steps=30 if FAST else 100)
print(f"training loss {float(ref.initial_loss):.4f} -> {float(ref.loss):.4f} in {int(ref.stats['num_steps'])} steps")
print(f"max pole error: PO-MOESP {pole_error(start.model):.4f}, refined {pole_error(ref.model):.4f}")

# %% [markdown]
# ## Simulated against true outputs
#
# On the validation experiment (coloured noise too), each model is simulated from its
# own least-squares initial state (eq. 16) and compared with the noise-free true output.

# %%
def validate(model):
    x0 = locojax.estimate_x0(model, u_val, y_val_c)
    return np.asarray(locojax.simulate(model, u_val, x0))


sims = {"PO-MOESP": validate(start.model), "refined": validate(ref.model)}
for name, y_hat in sims.items():
    print(f"{name:9s} VAF vs the true output: {float(vaf(y_val, y_hat)):.2f} %")

show = slice(0, 200)
fig, axes = plt.subplots(2, 1, figsize=(9, 4.5), sharex=True)
for k, ax in enumerate(axes):
    ax.plot(np.asarray(y_val_c)[show, k], color="0.75", lw=0.8, label="measured (coloured noise)")
    ax.plot(np.asarray(y_val)[show, k], color="k", lw=1.4, label="true")
    ax.plot(sims["PO-MOESP"][show, k], color="tab:blue", lw=1.0, ls="--", label="PO-MOESP")
    ax.plot(sims["refined"][show, k], color="tab:red", lw=1.0, ls=":", label="refined")
    ax.set_ylabel(f"y{k + 1}")
axes[0].legend(fontsize=7, ncol=4, loc="upper right")
axes[-1].set_xlabel("sample")
axes[0].set_title("validation: simulated vs true outputs")
fig.tight_layout()
fig.savefig("identification_tour_outputs.png", dpi=80)
