"""Figures of chapter 3 (Fig. 3.2-3.4, 3.5-3.12) from :mod:`fpse_lab.model.gas_spring` and
:mod:`fpse_lab.analysis.limit_cycle`.

Each function computes what it needs (simulations of eq. 3.11) and returns a matplotlib
``Figure`` drawn without pyplot (``plots.common.new_figure``); the caller saves it.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from matplotlib.figure import Figure

from ..analysis.limit_cycle import AmplitudeMap, spectrum
from ..model import gas_spring as gs
from .common import caption, new_figure

__all__ = [
    "root_locus_figure",
    "root_locus_panels_figure",
    "time_response_figure",
    "phase_portraits_figure",
    "nonlinear_comparison_figure",
    "spectrum_comparison_figure",
    "amplitude_map_figure",
]

#: Values the thesis reads off Fig. 3.11 (oscillation frequencies, Hz) for annotation.
THESIS_FIG_3_11_HZ = {(0.0, 0.0): 24.2, (0.01, 0.01): 25.5}


def _figure(nrows: int = 1, ncols: int = 1, size=(6.4, 4.8)):
    fig = new_figure(*size)
    return fig, fig.subplots(nrows, ncols, squeeze=False)


def _draw_locus(ax, vary, values, kp, fl, coefficients):
    ev = gs.root_locus(vary, values, kp=kp, fl=fl, coefficients=coefficients)
    sc = ax.scatter(ev.real.ravel(), ev.imag.ravel(), c=np.repeat(values, 4), s=6, cmap="viridis")
    ax.axvline(0.0, color="k", lw=0.8)
    ax.axhline(0.0, color="k", lw=0.4)
    try:
        h = gs.hopf_point(vary, kp=kp, fl=fl, bracket=(min(values), max(values)), coefficients=coefficients)
    except ValueError:
        ax.set_title(f"{'kp' if vary == 'fl' else 'fl'} = {kp if vary == 'fl' else fl:g}: no crossing")
    else:
        ax.plot([0, 0], [h.omega, -h.omega], "rx", ms=9, label=f"Hopf {vary} = {h.value:.4f}")
        ax.legend(loc="upper left", fontsize=8)
        ax.set_title(f"{'kp' if vary == 'fl' else 'fl'} = {kp if vary == 'fl' else fl:g}")
    ax.set_xlabel("Re λ")
    ax.set_ylabel("Im λ")
    ax.grid(True, lw=0.3)
    return sc


def root_locus_figure(
    vary: str = "fl",
    values: Sequence[float] | None = None,
    kp: float = 0.0,
    fl: float = 0.0,
    coefficients="appendix_c",
) -> Figure:
    """Root locus of eq. 3.9 (Fig. 3.2: vary fl in [-1, 0] at kp = 0; Fig. 3.3: vary kp in
    [0, 1] at fl = 0), colour-coded by the varied parameter, with the Hopf point marked."""
    grid = (np.linspace(-1.0, 0.0, 101) if vary == "fl" else np.linspace(0.0, 1.0, 101)) if values is None \
        else np.asarray(values, dtype=float)
    fig, ax = _figure()
    sc = _draw_locus(ax[0, 0], vary, grid, kp, fl, coefficients)
    fig.colorbar(sc, ax=ax[0, 0], label=vary)
    caption(fig, f"Root locus, eq. 3.9 ({gs.get_coefficients(coefficients).name} coefficients)")
    return fig


def root_locus_panels_figure(
    kp_values: Sequence[float] = (0.2, 0.3, 0.6, 0.8),
    values: Sequence[float] | None = None,
    coefficients="appendix_c",
) -> Figure:
    """Fig. 3.4: root loci for fl in [-1, 0] at several kp (2 x 2 panels by default)."""
    grid = np.linspace(-1.0, 0.0, 101) if values is None else np.asarray(values, dtype=float)
    n = len(kp_values)
    ncols = 2 if n > 1 else 1
    nrows = int(np.ceil(n / ncols))
    fig, axes = _figure(nrows, ncols, size=(9, 3.6 * nrows))
    for ax, kp in zip(axes.ravel(), kp_values):
        sc = _draw_locus(ax, "fl", grid, kp, 0.0, coefficients)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    fig.colorbar(sc, ax=axes.ravel()[:n].tolist(), label="fl (load)")
    caption(fig, "Root loci, fl from -1 to 0 (eq. 3.9)")
    return fig


def time_response_figure(
    kp: float = 0.1,
    kc: float = 0.1,
    fl: float = 0.0,
    fc: float = 0.0,
    eps=(0.0, 0.0, 0.0),
    x0s: Sequence[Sequence[float]] = ((1, 0, 1, 0), (7, 0, 7, 0)),
    t_end: float = 60.0,
    coefficients="appendix_c",
) -> Figure:
    """Fig. 3.5-3.7: displacement responses x_d, x_p of eq. 3.11, one panel per initial
    condition (default: the cubic-spring case of Fig. 3.7)."""
    fig, axes = _figure(len(x0s), 1, size=(7, 2.8 * len(x0s)))
    for ax, x0 in zip(axes[:, 0], x0s):
        t, X = gs.simulate(t_end, x0, kp, kc, fl, fc, eps, coefficients, t_eval=max(2000, int(40 * t_end)))
        ax.plot(t, X[0], label="displacer x_d")
        ax.plot(t, X[2], label="power piston x_p")
        ax.set_title(f"ICs {tuple(float(v) for v in x0)}")
        ax.set_xlabel("nondimensional time")
        ax.set_ylabel("displacement (units)")
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=8)
    caption(fig, f"eq. 3.11: kp = {kp:g}, kc = {kc:g}, fl = {fl:g}, fc = {fc:g}, eps = {tuple(eps)}")
    return fig


def phase_portraits_figure(
    kp: float = 0.1,
    kc: float = 0.1,
    fl: float = 0.0,
    fc: float = 0.0,
    eps=(0.0, 0.0, 0.0),
    x0s: Sequence[Sequence[float]] = ((1, 0, 1, 0), (7, 0, 7, 0)),
    t_end: float = 100.0,
    coefficients="appendix_c",
) -> Figure:
    """Fig. 3.8: phase portraits (x_d, xdot_d) and (x_p, xdot_p) for several initial
    conditions, converging on the same limit cycle."""
    fig, axes = _figure(1, 2, size=(10, 4.5))
    for x0 in x0s:
        t, X = gs.simulate(t_end, x0, kp, kc, fl, fc, eps, coefficients, t_eval=max(4000, int(40 * t_end)))
        lab = f"ICs {tuple(float(v) for v in x0)}"
        axes[0, 0].plot(X[0], X[1], lw=0.7, label=lab)
        axes[0, 1].plot(X[2], X[3], lw=0.7, label=lab)
    for ax, name in zip(axes[0], ("displacer", "power piston")):
        ax.set_title(name)
        ax.set_xlabel("displacement (units)")
        ax.set_ylabel("velocity (units)")
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=8)
    caption(fig, f"Phase portraits, kp = {kp:g}, kc = {kc:g}, fl = {fl:g}")
    return fig


def nonlinear_comparison_figure(
    cases: Sequence[tuple[float, float]] = ((0.0, 0.0), (0.01, 0.01)),
    fl: float = -0.02,
    fc: float = 0.05,
    eps=(1.0, 1.0, 1.0),
    t_end: float = 300.0,
    show: float = 40.0,
    coefficients="appendix_c",
) -> Figure:
    """Fig. 3.9/3.10: steady responses with all nonlinear terms on, for (kp, kc) cases
    (the last ``show`` time units of a ``t_end`` run)."""
    fig, axes = _figure(2, 1, size=(7, 6))
    t_eval = np.linspace(t_end - show, t_end, int(50 * show) + 1)
    for kp, kc in cases:
        t, X = gs.simulate(t_end, (1, 0, 1, 0), kp, kc, fl, fc, eps, coefficients, t_eval=t_eval)
        lab = f"kp = {kp:g}, kc = {kc:g}"
        axes[0, 0].plot(t, X[0], label=lab)
        axes[1, 0].plot(t, X[2], label=lab)
    for ax, name in zip(axes[:, 0], ("displacer x_d", "power piston x_p")):
        ax.set_ylabel(name)
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=8)
    axes[1, 0].set_xlabel("nondimensional time")
    caption(fig, f"All nonlinear terms on: fl = {fl:g}, fc = {fc:g}, eps = {tuple(eps)}")
    return fig


def spectrum_comparison_figure(
    cases: Sequence[tuple[float, float]] = ((0.0, 0.0), (0.01, 0.01)),
    fl: float = -0.02,
    fc: float = 0.05,
    eps=(1.0, 1.0, 1.0),
    t_end: float = 500.0,
    window: float = 300.0,
    coefficients="appendix_c",
    mark_thesis: bool = True,
) -> Figure:
    """Fig. 3.11: amplitude spectra of x_p (Hz, 30 Hz design frequency) for (kp, kc) cases,
    with the thesis's printed peak frequencies (24.2 / 25.5 Hz) as dashed lines."""
    fig, axes = _figure()
    ax = axes[0, 0]
    t_eval = np.linspace(t_end - window, t_end, int(20 * window) + 1)
    for kp, kc in cases:
        t, X = gs.simulate(t_end, (1, 0, 1, 0), kp, kc, fl, fc, eps, coefficients, t_eval=t_eval)
        f, a = spectrum(t, X[2])
        line, = ax.plot(f, a, label=f"kp = {kp:g}, kc = {kc:g}: peak {f[np.argmax(a)]:.2f} Hz")
        thesis = THESIS_FIG_3_11_HZ.get((float(kp), float(kc)))
        if mark_thesis and thesis is not None:
            ax.axvline(thesis, ls="--", color=line.get_color(), lw=0.8, label=f"thesis {thesis} Hz")
    ax.set_xlim(0, 100)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("amplitude of x_p (units)")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Frequency spectrum comparison (Fig. 3.11)")
    return fig


def amplitude_map_figure(amap: AmplitudeMap) -> Figure:
    """Fig. 3.12: steady amplitudes of x_d and x_p over (kp, kc) from
    :func:`fpse_lab.analysis.limit_cycle.amplitude_map`.  The linear Hopf point kp(fl) is drawn
    as a dashed line (above it the origin is stable and the response decays); points below it
    whose amplitude had not settled by ``t_end`` are marked with red dots."""
    fig, axes = _figure(1, 2, size=(11, 4.5))
    for ax, A, name in zip(axes[0], (amap.amplitude_xd, amap.amplitude_xp), ("displacer", "power piston")):
        m = ax.pcolormesh(amap.kc, amap.kp, A, shading="nearest", cmap="viridis")
        fig.colorbar(m, ax=ax, label="peak |x| (units)")
        KP, KC = np.meshgrid(amap.kp, amap.kc, indexing="ij")
        nc = ~amap.converged & ~amap.origin_stable
        if nc.any():
            ax.plot(KC[nc], KP[nc], "r.", ms=3, label="not settled")
        try:
            h = gs.hopf_point("kp", fl=amap.fl, bracket=(0.0, 2.0), coefficients=amap.coefficients)
        except ValueError:
            pass
        else:
            if amap.kp.min() <= h.value <= amap.kp.max():
                ax.axhline(h.value, color="w", ls="--", lw=1, label=f"Hopf kp = {h.value:.3f} (origin stable above)")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, loc="upper right")
        ax.set_xlabel("kc (cubic spring)")
        ax.set_ylabel("kp (linear spring)")
        ax.set_title(name)
    caption(fig, f"Amplitude map (Fig. 3.12): fl = {amap.fl:g}, fc = {amap.fc:g}, eps = {amap.eps}")
    return fig
