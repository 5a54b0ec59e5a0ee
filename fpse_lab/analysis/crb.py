"""Cramer-Rao bound of damped sinusoids with a baseline in white or autoregressive Gaussian noise.

For the model of decay.py (a polynomial baseline, damped modes ``A_i exp(-sigma_i t)
cos(omega_i t - phi_i)`` and optionally an undamped limit cycle) in Gaussian noise of covariance
``Sigma``, the Fisher information is ``F = J^T Sigma^-1 J`` (J the model's Jacobian at the true
parameters), and no unbiased estimator beats ``F^-1``. For white noise ``Sigma^-1 = I / s^2``;
for AR(p) noise ``Sigma^-1 = W^T W / s_e^2`` with W the exact whitening filter (noise.whiten),
so ``F = J_w^T J_w / s_e^2``. The bound on zeta, f_n and f_d follows by the delta method, like
every estimate here (modal.py).
Reference: Yao & Pandit, "Cramer-Rao lower bounds for a damped sinusoidal process", IEEE Trans.
Signal Processing 43(4), 878-885, 1995; Kay, *Fundamentals of Statistical Signal Processing:
Estimation Theory*, 1993, ch. 3 (the general Gaussian form used here, eq. 3.31).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from fpse_lab.analysis.decay import DampedSinusoid, Structure, Terms, inverse_normal
from fpse_lab.analysis.modal import ModeEstimate
from fpse_lab.analysis.noise import NoiseModel, white, whiten


def cramer_rao_bound(t: np.ndarray, offset: float, modes: Sequence[DampedSinusoid],
                     noise_std: float, *, baseline_order: int = 0, sustained: DampedSinusoid | None = None,
                     noise: NoiseModel | None = None) -> tuple[ModeEstimate, ...]:
    """The bound for each mode at the true parameters, sampled at times ``t`` [s].

    Returns one ModeEstimate per mode whose values are the true zeta, f_n, f_d and whose
    ``*_stderr`` fields are the square roots of their Cramer-Rao bounds. The offset is always
    a parameter (it is what a probe rest position is), so the bound includes its correlation
    with the slow modes; ``baseline_order`` 1 or 2 adds a drift polynomial, ``sustained`` an
    undamped limit cycle (its ``sigma_per_s`` is ignored: known to be 0). ``noise`` is the
    noise model (default: white of std ``noise_std``).
    """
    t = np.asarray(t, dtype=float)
    st = Structure(baseline_order, len(modes), sustained is not None)
    comps = list(modes) + ([sustained] if sustained is not None else [])
    beta = np.zeros(st.n_linear)
    beta[0] = offset
    nb = baseline_order + 1
    for i, c in enumerate(comps):
        beta[nb + 2 * i] = c.amplitude * math.cos(c.phase_rad)
        beta[nb + 2 * i + 1] = c.amplitude * math.sin(c.phase_rad)
    theta = [v for m in modes for v in (m.sigma_per_s, m.omega_rad_s)]
    if sustained is not None:
        theta.append(sustained.omega_rad_s)
    noise = noise if noise is not None else white(noise_std)
    J = whiten(Terms(t, np.array(theta), st).jacobian(beta), noise)
    cov = noise.innovation_std**2 * inverse_normal(J)
    out = []
    for i, m in enumerate(modes):
        j = st.n_linear + 2 * i
        out.append(ModeEstimate.from_sigma_omega(m.sigma_per_s, m.omega_rad_s, cov[j:j + 2, j:j + 2]))
    return tuple(out)
