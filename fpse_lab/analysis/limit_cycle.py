"""Steady oscillations of the chapter-3 gas-spring model, measured on its simulations (section 3.2).

``limit_cycle`` simulates eq. 3.11 (``model.gas_spring.simulate``), discards the transient and
measures the last ``window`` time units: peak amplitudes, half ranges, means, the drift between
the window's halves, and the frequency from ``spectrum.spectral_peak`` (Candan's interpolated DFT
peak, the estimator identify uses on measured records). ``amplitude_map`` does the same for a
(kp, kc) grid integrated as one ODE system (``model.gas_spring.simulate_grid``, Fig. 3.12);
``spectrum`` is the amplitude spectrum of Fig. 3.11.

Everything is nondimensional, as in the thesis; frequencies in Hz use the 30 Hz design
frequency of Appendix A (``gas_spring.to_hz``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..model import gas_spring as gs
from .modal import NotIdentifiable
from .spectrum import spectral_peak


def _peak_abs(X: np.ndarray) -> np.ndarray:
    """Peak |x| along the last axis, refined by a parabola through the largest sample and its
    neighbours (samples must be evenly spaced)."""
    A = np.abs(X)
    n = A.shape[-1]
    k = np.clip(np.argmax(A, axis=-1), 1, n - 2)
    ym = np.take_along_axis(A, (k - 1)[..., None], -1)[..., 0]
    y0 = np.take_along_axis(A, k[..., None], -1)[..., 0]
    yp = np.take_along_axis(A, (k + 1)[..., None], -1)[..., 0]
    den = ym - 2.0 * y0 + yp
    with np.errstate(divide="ignore", invalid="ignore"):
        corr = np.where(den < 0, -0.125 * (yp - ym) ** 2 / den, 0.0)
    return np.maximum(y0, y0 + corr)


def cycle_omega(t: np.ndarray, x: np.ndarray) -> float:
    """Nondimensional angular frequency of a steady oscillation sampled evenly at ``t``
    (``spectrum.spectral_peak``); NaN if the record holds no oscillation."""
    dt = float(t[1] - t[0])
    y = np.asarray(x, dtype=float)
    if not np.ptp(y) > 1e-12 * max(1.0, float(np.max(np.abs(y)))):
        return math.nan
    try:
        return 2.0 * math.pi * spectral_peak(y, 1.0 / dt, 0.0, min_hz=1.5 / (dt * y.size)).freq_hz
    except NotIdentifiable:
        return math.nan


@dataclass(frozen=True)
class LimitCycle:
    """Steady oscillation of eq. 3.11 measured over the last ``window`` time units.

    ``amplitude_*`` is the peak displacement max|x| (what the thesis reads off Fig. 3.7-3.10),
    ``half_range_*`` is (max - min)/2 and ``mean_*`` the offset (the quadratic HOT2/HOT3 terms
    make the cycle asymmetric).  ``omega`` is in nondimensional rad per unit time, ``frequency_hz``
    uses the 30 Hz design frequency of Appendix A.  ``drift`` is the relative change of the
    amplitudes between the two halves of the window; ``converged`` means drift < tolerance.
    """

    amplitude_xd: float
    amplitude_xp: float
    half_range_xd: float
    half_range_xp: float
    mean_xd: float
    mean_xp: float
    omega: float
    frequency_hz: float
    period: float
    drift: float
    converged: bool


def _window_stats(X: np.ndarray):
    """Amplitude, half-range, mean of x_d and x_p and the drift between the window halves.

    X has shape (4, ..., m) with m evenly spaced samples over the window.
    """
    m = X.shape[-1]
    P = X[[0, 2]]
    amp = _peak_abs(P)
    half_range = 0.5 * (P.max(axis=-1) - P.min(axis=-1))
    mean = P.mean(axis=-1)
    a1 = _peak_abs(P[..., : m // 2 + 1])
    a2 = _peak_abs(P[..., m // 2:])
    drift = np.max(np.abs(a2 - a1) / np.maximum(np.maximum(a1, a2), 1e-3), axis=0)
    return amp, half_range, mean, drift


def limit_cycle(
    kp: float = 0.0,
    kc: float = 0.0,
    fl: float = 0.0,
    fc: float = 0.0,
    eps: Sequence[float] = (0.0, 0.0, 0.0),
    x0: Sequence[float] = (1.0, 0.0, 1.0, 0.0),
    t_end: float = 300.0,
    window: float = 60.0,
    dt_sample: float = 0.05,
    coefficients: str | gs.Coefficients = "appendix_c",
    rtol: float = 1e-9,
    atol: float = 1e-11,
    drift_tol: float = 1e-3,
    design_frequency_hz: float = gs.DESIGN_FREQUENCY_HZ,
) -> LimitCycle:
    """Simulate eq. 3.11 from ``x0`` and measure the steady oscillation (section 3.2).

    The first ``t_end - window`` time units are discarded as transient; amplitudes and the
    frequency are measured on the last ``window`` units, sampled every ``dt_sample``. A response
    that decays to the origin gives amplitudes near zero and ``converged=False`` until it has
    died out.
    """
    tw = gs.window_times(t_end, window, dt_sample)
    t, X = gs.simulate(t_end, x0, kp, kc, fl, fc, eps, coefficients, t_eval=tw, rtol=rtol, atol=atol)
    amp, half, mean, drift = _window_stats(X)
    omega = cycle_omega(t, X[2])
    return LimitCycle(
        amplitude_xd=float(amp[0]),
        amplitude_xp=float(amp[1]),
        half_range_xd=float(half[0]),
        half_range_xp=float(half[1]),
        mean_xd=float(mean[0]),
        mean_xp=float(mean[1]),
        omega=omega,
        frequency_hz=float(gs.to_hz(omega, design_frequency_hz)),
        period=2.0 * np.pi / omega if omega > 0 else float("nan"),
        drift=float(drift),
        converged=bool(drift < drift_tol),
    )


def spectrum(t: np.ndarray, x: np.ndarray, design_frequency_hz: float = gs.DESIGN_FREQUENCY_HZ, pad: int = 8):
    """One-sided amplitude spectrum of an evenly sampled nondimensional signal (Fig. 3.11).

    The mean is removed, a Hann window applied (amplitude-corrected, so a sinusoid of
    amplitude A peaks near A) and the record zero-padded to ``pad`` times its length to
    interpolate the peak. Returns ``(frequency_hz, amplitude)``; frequencies use the design
    frequency of Appendix A (nondimensional time tau = 2 pi f_design t, see ``gas_spring.to_hz``).
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    dt = np.diff(t)
    dtau = float(np.mean(dt))
    if not np.allclose(dt, dtau, rtol=1e-6, atol=1e-12):
        raise ValueError("spectrum needs evenly spaced samples")
    n = x.size
    w = np.hanning(n)
    nfft = int(pad) * n
    X = np.fft.rfft((x - x.mean()) * w, n=nfft)
    amp = 2.0 * np.abs(X) / w.sum()
    cycles_per_tau = np.fft.rfftfreq(nfft, dtau)
    return gs.to_hz(2.0 * np.pi * cycles_per_tau, design_frequency_hz), amp


@dataclass(frozen=True, eq=False)
class AmplitudeMap:
    """Steady amplitudes of eq. 3.11 over a (kp, kc) grid (Fig. 3.12).

    Arrays have shape (len(kp), len(kc)); entry [i, j] is kp[i], kc[j].  Amplitudes are peak
    displacements max|x| over the measurement window, as in :class:`LimitCycle`.
    ``origin_stable`` is True where all eigenvalues of eq. 3.9 have negative real part (kp
    beyond the Hopf point for this fl): there the response decays towards zero and
    ``converged`` is typically False only because it has not died out yet.
    """

    kp: np.ndarray
    kc: np.ndarray
    amplitude_xd: np.ndarray
    amplitude_xp: np.ndarray
    half_range_xd: np.ndarray
    half_range_xp: np.ndarray
    omega: np.ndarray
    frequency_hz: np.ndarray
    drift: np.ndarray
    converged: np.ndarray
    origin_stable: np.ndarray
    fl: float
    fc: float
    eps: tuple[float, float, float]
    t_end: float
    window: float
    coefficients: str = "appendix_c"
    nfev: int = 0


def amplitude_map(
    kp_values: Sequence[float],
    kc_values: Sequence[float],
    fl: float = -0.02,
    fc: float = 0.05,
    eps: Sequence[float] = (1.0, 1.0, 1.0),
    x0: Sequence[float] = (1.0, 0.0, 1.0, 0.0),
    t_end: float = 300.0,
    window: float = 60.0,
    dt_sample: float = 0.05,
    coefficients: str | gs.Coefficients = "appendix_c",
    rtol: float = 1e-9,
    atol: float = 1e-11,
    drift_tol: float = 1e-3,
    design_frequency_hz: float = gs.DESIGN_FREQUENCY_HZ,
) -> AmplitudeMap:
    """Steady amplitudes of x_d and x_p over a (kp, kc) grid, Fig. 3.12 (eq. 3.11).

    Defaults are the thesis's Fig. 3.12 setting: fl = -0.02 and all nonlinear terms on
    (eps = 1, Ulusoy's cubic load fc = 0.05). The whole grid is integrated as ONE ODE system
    (``gas_spring.simulate_grid``) and measured as in :func:`limit_cycle`; the map agrees with
    point-by-point :func:`limit_cycle` to about 1e-6 (benchmarks/amplitude_map.py checks this).
    """
    kp_values = np.atleast_1d(np.asarray(kp_values, dtype=float))
    kc_values = np.atleast_1d(np.asarray(kc_values, dtype=float))
    KP, KC = np.meshgrid(kp_values, kc_values, indexing="ij")
    c = gs.get_coefficients(coefficients)
    eps = tuple(float(e) for e in eps)
    tw = gs.window_times(t_end, window, dt_sample)
    X, nfev = gs.simulate_grid(KP.ravel(), KC.ravel(), tw, fl, fc, eps, x0, c, rtol, atol)
    amp, half, _, drift = _window_stats(X)
    n = KP.size
    omega = np.array([cycle_omega(tw, X[2, k]) for k in range(n)])
    shape = KP.shape
    stable = np.array([np.max(gs.eigenvalues(float(k), fl, c).real) < 0.0 for k in kp_values])
    return AmplitudeMap(
        kp=kp_values,
        kc=kc_values,
        amplitude_xd=amp[0].reshape(shape),
        amplitude_xp=amp[1].reshape(shape),
        half_range_xd=half[0].reshape(shape),
        half_range_xp=half[1].reshape(shape),
        omega=omega.reshape(shape),
        frequency_hz=gs.to_hz(omega, design_frequency_hz).reshape(shape),
        drift=drift.reshape(shape),
        converged=(drift < drift_tol).reshape(shape),
        origin_stable=np.repeat(stable[:, None], kc_values.size, axis=1),
        fl=float(fl),
        fc=float(fc),
        eps=eps,  # type: ignore[arg-type]
        t_end=float(t_end),
        window=float(window),
        coefficients=c.name,
        nfev=nfev,
    )
