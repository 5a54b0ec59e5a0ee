"""A fast DOP853 for small ODE systems whose right-hand side works on plain floats.

``scipy.integrate.solve_ivp(method="DOP853")`` spends most of its time in numpy calls on
4-element arrays (about 170 us per step for the engine, whose own right-hand side costs 3 us).
This module runs the same method -- Dormand and Prince's 8(5,3) pair with the coefficients,
error norm and step-size control of scipy's ``DOP853`` (Hairer, Norsett, Wanner, "Solving
Ordinary Differential Equations I", section II.10) -- as one Python function generated for the
system's size, with every stage unrolled into float arithmetic and every zero coefficient
dropped. The right-hand side is called as ``fun(t, y0, y1, ..., y_{n-1})`` and returns a tuple
of n floats, or, faster, is an ``InlineRHS``: source text written into every stage, so that a
step makes no Python calls at all. Only the step loop is sequential; the 7th-order dense output at the requested
times is evaluated afterwards in numpy for all steps at once (with ``vfun``, a vectorised
right-hand side for the three extra stages, or with ``fun`` in a loop).

Every integration is bounded: it raises :class:`IntegrationError` (naming the time reached)
when the step size falls below ten units in the last place of t, when the state stops being
finite, when the arithmetic overflows or divides by zero, or when ``max_steps`` accepted and
rejected steps have been taken (default :data:`MAX_STEPS`), so that no set of parameters can
keep it running without end.

``steps=`` replays a given step sequence without error control. Finite-difference Jacobians of
a simulation (the fit) use it: the nominal run chooses the steps, the perturbed runs reuse
them, so the difference quotients are smooth in the parameters instead of carrying the noise
of a step-size controller that changes its mind.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from functools import lru_cache
from itertools import chain
from typing import Callable, Sequence

import numpy as np
from scipy.integrate._ivp import dop853_coefficients as _c

SAFETY = 0.9
_CHUNK = 2048  # output times per block of the dense output
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0
_EXPONENT = -1.0 / 8.0  # error estimator of order 7
MAX_STEPS = 100_000  # default step budget of one call (accepted + rejected): about 2 s of CPU for the engine


class IntegrationError(RuntimeError):
    """An integration stopped before its end.

    ``t`` is the time reached (the end of the last accepted step), ``t_end`` where it was going,
    ``reason`` why it stopped (step size too small, state not finite, step budget exhausted,
    arithmetic error).
    """

    def __init__(self, t: float, t_end: float, reason: str):
        self.t, self.t_end, self.reason = float(t), float(t_end), reason
        super().__init__(f"integration stopped at t = {self.t:.6g} of {self.t_end:.6g}: {reason}")

_N_STAGES = _c.N_STAGES  # 12; stage 13 is f(t + h, y_new), reused as the next step's first stage
_A, _B, _C, _E3, _E5, _D = _c.A, _c.B, _c.C, _c.E3, _c.E5, _c.D
# Stages the dense output needs (the weights B, the extra stages and D use no others): stored per step.
_STORED = tuple(int(i) for i in np.nonzero(np.any(_A[_N_STAGES + 1:, :_N_STAGES + 1] != 0, axis=0)
                                           | np.any(_D[:, :_N_STAGES + 1] != 0, axis=0)
                                           | (np.arange(_N_STAGES + 1) == 0) | (np.arange(_N_STAGES + 1) == _N_STAGES)
                                           | np.append(_B != 0, False))[0])


@dataclass(frozen=True)
class Solution:
    """States at the requested times and what it took to get them."""

    y: np.ndarray  # (n, len(t_eval))
    steps: np.ndarray  # accepted step boundaries, t_eval[0] ... t_eval[-1]
    nfev: int
    rejected: int


def _lin(terms: list[tuple[float, str]]) -> str:
    """Source text of sum(coef * name), skipping zeros."""
    parts = [f"{float(coef)!r} * {name}" for coef, name in terms if coef != 0.0]
    return " + ".join(parts) if parts else "0.0"


@dataclass(frozen=True)
class InlineRHS:
    """A right-hand side given as source text, inlined into every stage of the generated loop.

    ``source``: Python statements (indented from column 0) that read the state ``X0 ... X{n-1}``,
    the time ``T`` and the constants named in ``constants``, and set ``D0 ... D{n-1}``; its own
    names must not start with an underscore nor be one of the loop's (t, h, y0.., k0_0.., n0..); an output
    listed in ``aliases`` (output -> input) is that input and is not computed. ``values`` are the
    constants' values; ``fun`` is the same right-hand side as an ordinary function (for the
    starting step and checks), ``vfun`` optionally vectorised (for the dense output).
    """

    source: str
    n: int
    constants: tuple[str, ...]
    values: tuple[float, ...]
    fun: Callable[..., tuple]
    vfun: Callable | None = None
    aliases: tuple[tuple[int, int], ...] = ()

    def __call__(self, t, *y):
        return self.fun(t, *y)


def _stage(n: int, s: int, t_expr: str, inputs: list[str], inline: tuple | None) -> list[str]:
    """Source lines (at 12 spaces) computing stage ``s``'s derivative k{s}_j from ``inputs``."""
    pad = " " * 12
    outs = [f"k{s}_{j}" for j in range(n)]
    if inline is None:
        return [f"{pad}{', '.join(outs)}, = fun({t_expr}, {', '.join(inputs)})"]
    source, aliases = inline
    alias = dict(aliases)
    lines = [f"{pad}X{j} = {expr}" for j, expr in enumerate(inputs)]
    if re.search(r"\bT\b", source):
        lines.append(f"{pad}T = {t_expr}")
    body = re.sub(r"\bD(\d+)\b", lambda m: f"k{s}_{m.group(1)}", source)
    lines += [pad + line for line in body.splitlines() if line.strip()]
    lines += [f"{pad}k{s}_{j} = X{i}" for j, i in sorted(alias.items())]
    return lines


@lru_cache(maxsize=64)
def _stepper(n: int, inline: tuple | None = None, constants: tuple[str, ...] = ()):
    """Generate the unrolled integration loop for an n-dimensional system.

    ``inline`` = (source, aliases) of an ``InlineRHS``: its statements are written into every
    stage instead of a call of ``fun``; ``constants`` are unpacked into locals from ``consts``.
    """
    y = [f"y{j}" for j in range(n)]
    lines = ["def run(fun, t, t_end, Y, F, h_abs, rtol, atol, max_step, fixed, store, consts, max_steps):"]
    w = lines.append
    if constants:
        w(f"    {', '.join(constants)}, = consts")
    w(f"    {', '.join(y)}, = Y")
    w(f"    {', '.join(f'k0_{j}' for j in range(n))}, = F")
    for j in range(n):
        w(f"    at{j} = atol[{j}]")
    w("    nfev = 0")
    w("    rejected = 0")
    w("    i_fixed = 0")
    w("    append = store.append")
    w("    while t < t_end:")
    w("        if fixed is not None:")
    w("            i_fixed += 1")
    w("            t_new = fixed[i_fixed]")
    w("            h = t_new - t")
    w("        else:")
    w("            min_step = 10.0 * (math.nextafter(t, math.inf) - t)")
    w("            if h_abs > max_step:")
    w("                h_abs = max_step")
    w("            elif h_abs < min_step:")
    w("                h_abs = min_step")
    w("        rejected_now = False")
    w("        while True:")
    w("            if fixed is None:")
    w("                if len(store) + rejected >= max_steps:")
    w("                    raise IntegrationError(t, t_end, f'step budget of {max_steps} steps exhausted')")
    w("                if not h_abs >= min_step:")
    w("                    raise IntegrationError(t, t_end, 'step size became too small (the state may have "
      "stopped being finite)')")
    w("                t_new = t + h_abs")
    w("                if t_new > t_end:")
    w("                    t_new = t_end")
    w("                h = t_new - t")
    for s in range(1, _N_STAGES):
        inputs = [f"y{j} + h * ({_lin([(_A[s, m], f'k{m}_{j}') for m in range(s)])})" for j in range(n)]
        lines += _stage(n, s, f"t + {float(_C[s])!r} * h", inputs, inline)
    for j in range(n):
        w(f"            n{j} = y{j} + h * ({_lin([(_B[m], f'k{m}_{j}') for m in range(_N_STAGES)])})")
    last = _N_STAGES
    lines += _stage(n, last, "t_new", [f"n{j}" for j in range(n)], inline)
    w(f"            nfev += {_N_STAGES}")
    w("            if fixed is not None:")
    w("                break")
    w("            _e5 = 0.0")
    w("            _e3 = 0.0")
    for j in range(n):
        w(f"            _a = y{j} if y{j} >= 0.0 else -y{j}")
        w(f"            _b = n{j} if n{j} >= 0.0 else -n{j}")
        w(f"            _sc = at{j} + rtol * (_a if _a > _b else _b)")
        w(f"            _d = ({_lin([(_E5[m], f'k{m}_{j}') for m in range(last + 1)])}) / _sc")
        w("            _e5 += _d * _d")
        w(f"            _d = ({_lin([(_E3[m], f'k{m}_{j}') for m in range(last + 1)])}) / _sc")
        w("            _e3 += _d * _d")
    w("            if _e5 == 0.0 and _e3 == 0.0:")
    w("                err = 0.0")
    w("            else:")
    w(f"                err = abs(h) * _e5 / math.sqrt((_e5 + 0.01 * _e3) * {n})")
    w("            if err < 1.0:")
    w("                factor = MAX_FACTOR if err == 0.0 else min(MAX_FACTOR, SAFETY * err ** EXPONENT)")
    w("                if rejected_now and factor > 1.0:")
    w("                    factor = 1.0")
    w("                h_abs *= factor")
    w("                break")
    w("            h_abs *= max(MIN_FACTOR, SAFETY * err ** EXPONENT)")
    w("            rejected_now = True")
    w("            rejected += 1")
    ks = ", ".join(f"k{m}_{j}" for m in _STORED for j in range(n))
    w(f"        append((t, h, {', '.join(y)}, {ks}))")
    w("        t = t_new")
    w(f"        {', '.join(y)} = {', '.join(f'n{j}' for j in range(n))}")
    w(f"        {', '.join(f'k0_{j}' for j in range(n))} = {', '.join(f'k{last}_{j}' for j in range(n))}")
    w("    return nfev, rejected")
    namespace = {"math": math, "SAFETY": SAFETY, "MIN_FACTOR": MIN_FACTOR, "MAX_FACTOR": MAX_FACTOR,
                 "EXPONENT": _EXPONENT, "IntegrationError": IntegrationError}
    exec(compile("\n".join(lines), f"<dop853 stepper n={n}{' inline' if inline else ''}>", "exec"), namespace)
    return namespace["run"]


def _rms(v: np.ndarray) -> float:
    return float(np.linalg.norm(v) / math.sqrt(v.size))


def initial_step(fun, t0: float, y0: np.ndarray, f0: np.ndarray, t_end: float, rtol: float, atol: np.ndarray,
                 max_step: float) -> float:
    """Hairer's starting step (scipy's ``select_initial_step`` for order 7)."""
    length = t_end - t0
    scale = atol + np.abs(y0) * rtol
    d0, d1 = _rms(y0 / scale), _rms(f0 / scale)
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, length)
    f1 = np.array(fun(t0 + h0, *(y0 + h0 * f0)))
    d2 = _rms((f1 - f0) / scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    return float(min(100 * h0, h1, length, max_step))


def dop853(fun: Callable[..., tuple], t_eval, y0, rtol: float = 1e-10, atol=1e-12, vfun: Callable | None = None,
           max_step: float = math.inf, first_step: float | None = None, steps: Sequence[float] | None = None,
           max_steps: int = MAX_STEPS) -> Solution:
    """Integrate ``y' = fun(t, *y)`` from ``t_eval[0]`` to ``t_eval[-1]``; states at ``t_eval``.

    Parameters
    ----------
    fun : callable or InlineRHS
        ``fun(t, y0, ..., y_{n-1}) -> tuple`` of n floats.
    t_eval : array_like
        Increasing output times; the integration runs from the first to the last.
    y0 : array_like
        State at ``t_eval[0]``.
    rtol, atol : float, float or array_like
        Tolerances, as scipy's DOP853 means them: the same problem with the same tolerances
        takes the same steps.
    vfun : callable, optional
        ``vfun(t, Y)`` with ``t`` of shape (m,) and ``Y`` of shape (n, m), vectorised right-hand
        side for the dense output.
    max_step, first_step : float, optional
        Largest step; first step (Hairer's choice if None).
    steps : sequence of float, optional
        Replay this step sequence (a previous ``Solution.steps``) without error control.
    max_steps : int
        Step budget (accepted plus rejected steps).

    Returns
    -------
    Solution
        ``y`` of shape (n, len(t_eval)), the accepted step boundaries, evaluations, rejections.

    Raises
    ------
    IntegrationError
        The step size became too small, the state stopped being finite, the arithmetic failed
        (overflow, division by zero) or the step budget was exhausted; ``.t`` is the time reached.
    ValueError
        ``t_eval`` is empty or decreasing, or ``steps`` does not span it.

    Examples
    --------
    >>> import numpy as np
    >>> sol = dop853(lambda t, x, v: (v, -x), np.linspace(0.0, np.pi, 3), (1.0, 0.0))
    >>> bool(abs(sol.y[0, -1] + 1.0) < 1e-9)
    True
    """
    t_eval = np.asarray(t_eval, dtype=float)
    y0 = np.asarray(y0, dtype=float)
    n = y0.size
    if t_eval.ndim != 1 or t_eval.size == 0:
        raise ValueError("t_eval must be a non-empty 1-D array")
    if t_eval.size > 1 and np.any(np.diff(t_eval) < 0):
        raise ValueError("t_eval must be increasing")
    t0, t_end = float(t_eval[0]), float(t_eval[-1])
    atol_v = np.broadcast_to(np.asarray(atol, dtype=float), (n,)).copy()
    if t_end == t0:
        return Solution(np.repeat(y0[:, None], t_eval.size, axis=1), np.array([t0]), 0, 0)
    try:
        f0 = np.array(fun(t0, *y0), dtype=float)
    except (ZeroDivisionError, OverflowError, ValueError, TypeError) as exc:
        raise IntegrationError(t0, t_end, f"arithmetic error in the right-hand side ({exc})") from None
    if not np.all(np.isfinite(f0)) or not np.all(np.isfinite(y0)):
        raise IntegrationError(t0, t_end, "the initial state or its derivative is not finite")
    fixed = None
    if steps is not None:
        fixed = [float(s) for s in steps]
        if fixed[0] != t0 or fixed[-1] != t_end:
            raise ValueError("steps must run from t_eval[0] to t_eval[-1]")
        h_abs = 0.0
    else:
        h_abs = float(initial_step(fun, t0, y0, f0, t_end, rtol, atol_v, max_step) if first_step is None else first_step)
    store: list[tuple] = []
    if isinstance(fun, InlineRHS):
        run = _stepper(n, (fun.source, fun.aliases), fun.constants)
        consts = fun.values
        vfun = fun.vfun if vfun is None else vfun
    else:
        run, consts = _stepper(n), ()
    try:
        nfev, rejected = run(fun, t0, t_end, tuple(y0.tolist()), tuple(f0.tolist()), float(h_abs), float(rtol),
                             tuple(atol_v.tolist()), float(max_step), fixed, store, consts, int(max_steps))
    except (ZeroDivisionError, OverflowError, ValueError, TypeError) as exc:  # in the right-hand side
        reached = store[-1][0] + store[-1][1] if store else t0
        raise IntegrationError(reached, t_end, f"arithmetic error in the right-hand side ({exc})") from None
    data = np.fromiter(chain.from_iterable(store), float, count=len(store) * (2 + n + n * len(_STORED)))
    data = data.reshape(len(store), -1)
    y = _dense(fun, vfun, data, n, t_eval)
    return Solution(y, np.append(data[:, 0], t_end), nfev + 1 + 3 * len(store), rejected)


def _dense(fun, vfun, data: np.ndarray, n: int, t_eval: np.ndarray) -> np.ndarray:
    """DOP853's 7th-order dense output at ``t_eval`` for all steps at once.

    ``data`` rows are (t, h, y_old, k_s for s in _STORED) of each step.
    """
    ts, hs = data[:, 0], data[:, 1]
    seg = np.clip(np.searchsorted(ts, t_eval, side="right") - 1, 0, len(ts) - 1)
    used = np.flatnonzero(np.bincount(seg, minlength=len(ts)))  # only steps that hold an output time
    d = data[used]
    m = len(used)
    hu, tu, yu = d[:, 1], d[:, 0], d[:, 2:2 + n]
    k = np.zeros((_c.N_STAGES_EXTENDED, n, m))
    k[list(_STORED)] = d[:, 2 + n:].reshape(m, len(_STORED), n).transpose(1, 2, 0)
    for s in range(_N_STAGES + 1, _c.N_STAGES_EXTENDED):
        ys = yu.T + hu * np.tensordot(_A[s, :s], k[:s], axes=1)  # (n, m)
        tt = tu + _C[s] * hu
        if vfun is not None:
            k[s] = np.asarray(vfun(tt, ys))
        else:
            k[s] = np.array([fun(ti, *yi) for ti, yi in zip(tt.tolist(), ys.T.tolist())]).T
    y_old = yu.T
    dy = hu * np.tensordot(_B, k[:_N_STAGES], axes=1)  # y_new - y_old, (n, m)
    coef = np.empty((_c.INTERPOLATOR_POWER, n, m))
    coef[0] = dy
    coef[1] = hu * k[0] - dy
    coef[2] = 2 * dy - hu * (k[_N_STAGES] + k[0])
    coef[3:] = hu * np.tensordot(_D, k, axes=1)
    where = np.searchsorted(used, seg)  # column of each output time among the used steps
    x_all = (t_eval - tu[where]) / hu[where]
    out = np.empty((n, t_eval.size))
    for a in range(0, t_eval.size, _CHUNK):  # chunks that stay in cache: about 2x faster
        w, x = where[a:a + _CHUNK], x_all[a:a + _CHUNK]
        xm = 1.0 - x
        o = np.take(coef[-1], w, axis=1)
        o *= x
        tmp = np.empty_like(o)
        for i, f in enumerate(range(_c.INTERPOLATOR_POWER - 2, -1, -1), start=1):
            np.take(coef[f], w, axis=1, out=tmp)
            o += tmp
            o *= xm if i % 2 == 1 else x
        np.take(y_old, w, axis=1, out=tmp)
        o += tmp
        out[:, a:a + _CHUNK] = o
    return out


def dop853_batch(vfun: Callable[[float, np.ndarray], np.ndarray], t_eval, y0, rtol: float = 1e-10, atol=1e-12,
                 max_step: float = math.inf, max_steps: int = MAX_STEPS) -> Solution:
    """DOP853 for N systems at once: ``vfun(t, Y)`` with ``Y`` of shape (n, N, m) (m = 1 while
    stepping, the number of steps in the dense output), returning the same shape.

    ``y0`` is (n, N). The steps are shared: each is the smallest that every system accepts
    (scipy's error norm per system, the largest of them), so every system is integrated at
    least as accurately as alone. Returns ``Solution.y`` of shape (n, N, len(t_eval)). Raises
    ``IntegrationError`` as ``dop853`` does.
    """
    t_eval = np.asarray(t_eval, dtype=float)
    y = np.array(y0, dtype=float)[:, :, None]
    n = y.shape[0]
    atol_v = np.broadcast_to(np.asarray(atol, dtype=float), (n,)).reshape(n, 1, 1)
    t, t_end = float(t_eval[0]), float(t_eval[-1])
    if t_end == t:
        return Solution(np.repeat(y, t_eval.size, axis=2), np.array([t]), 0, 0)
    f = np.asarray(vfun(t, y), dtype=float)
    scale = atol_v + np.abs(y) * rtol
    d0 = np.sqrt(np.mean((y / scale) ** 2, axis=0)).min()
    d1 = np.sqrt(np.mean((f / scale) ** 2, axis=0)).max()
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, t_end - t)
    f1 = np.asarray(vfun(t + h0, y + h0 * f))
    d2 = np.sqrt(np.mean(((f1 - f) / scale) ** 2, axis=0)).max() / h0
    h_abs = min(100 * h0, (0.01 / max(d1, d2, 1e-300)) ** (1 / 8), t_end - t, max_step)
    k = np.empty((_N_STAGES + 1,) + y.shape)
    ts, hs, ys, ks = [], [], [], []
    nfev, rejected = 2, 0
    a_rows = [_A[s, :s] for s in range(_N_STAGES)]
    while t < t_end:
        min_step = 10.0 * (math.nextafter(t, math.inf) - t)
        h_abs = min(max(h_abs, min_step), max_step)
        rejected_now = False
        while True:
            if len(ts) + rejected >= max_steps:
                raise IntegrationError(t, t_end, f"step budget of {max_steps} steps exhausted")
            if not h_abs >= min_step:
                raise IntegrationError(t, t_end, "step size became too small (the state may have stopped being finite)")
            t_new = min(t + h_abs, t_end)
            h = t_new - t
            k[0] = f
            for s in range(1, _N_STAGES):
                k[s] = vfun(t + _C[s] * h, y + h * np.tensordot(a_rows[s], k[:s], axes=1))
            y_new = y + h * np.tensordot(_B, k[:_N_STAGES], axes=1)
            k[_N_STAGES] = vfun(t_new, y_new)
            nfev += _N_STAGES
            sc = atol_v + rtol * np.maximum(np.abs(y), np.abs(y_new))
            e5 = np.sum((np.tensordot(_E5, k, axes=1) / sc) ** 2, axis=0)
            e3 = np.sum((np.tensordot(_E3, k, axes=1) / sc) ** 2, axis=0)
            with np.errstate(invalid="ignore", divide="ignore"):
                errs = np.where((e5 == 0) & (e3 == 0), 0.0, abs(h) * e5 / np.sqrt((e5 + 0.01 * e3) * n))
            err = float(np.max(errs))
            if not math.isfinite(err):
                err = math.inf
            if err < 1.0:
                factor = MAX_FACTOR if err == 0.0 else min(MAX_FACTOR, SAFETY * err**_EXPONENT)
                if rejected_now:
                    factor = min(1.0, factor)
                h_abs *= factor
                break
            h_abs *= max(MIN_FACTOR, SAFETY * err**_EXPONENT) if math.isfinite(err) else MIN_FACTOR
            rejected_now = True
            rejected += 1
        ts.append(t)
        hs.append(h)
        ys.append(y[:, :, 0].copy())
        ks.append(k[list(_STORED), :, :, 0].copy())
        t, y, f = t_new, y_new, k[_N_STAGES].copy()
    out = _dense_batch(vfun, np.array(ts), np.array(hs), np.array(ys), np.array(ks), t_eval)
    return Solution(out, np.append(ts, t_end), nfev + 3 * len(ts), rejected)


def _dense_batch(vfun, ts, hs, ys, ks, t_eval):
    """``_dense`` for ``dop853_batch``: ys (m, n, N), ks (m, stored, n, N) -> (n, N, len(t_eval))."""
    seg = np.clip(np.searchsorted(ts, t_eval, side="right") - 1, 0, len(ts) - 1)
    used = np.flatnonzero(np.bincount(seg, minlength=len(ts)))
    hu, tu = hs[used], ts[used]
    y_old = ys[used].transpose(1, 2, 0)  # (n, N, mu)
    n, nb, mu = y_old.shape
    k = np.zeros((_c.N_STAGES_EXTENDED, n, nb, mu))
    k[list(_STORED)] = ks[used].transpose(1, 2, 3, 0)
    for s in range(_N_STAGES + 1, _c.N_STAGES_EXTENDED):
        yst = y_old + hu * np.tensordot(_A[s, :s], k[:s], axes=1)
        k[s] = vfun(tu + _C[s] * hu, yst)
    dy = hu * np.tensordot(_B, k[:_N_STAGES], axes=1)
    coef = np.empty((_c.INTERPOLATOR_POWER, n, nb, mu))
    coef[0] = dy
    coef[1] = hu * k[0] - dy
    coef[2] = 2 * dy - hu * (k[_N_STAGES] + k[0])
    coef[3:] = hu * np.tensordot(_D, k, axes=1)
    where = np.searchsorted(used, seg)
    x = (t_eval - tu[where]) / hu[where]
    xm = 1.0 - x
    out = coef[-1][..., where] * x  # one coefficient gathered at a time: memory (n, N, len(t_eval))
    for i, fi in enumerate(range(_c.INTERPOLATOR_POWER - 2, -1, -1), start=1):
        out += coef[fi][..., where]
        out *= xm if i % 2 == 1 else x
    out += y_old[..., where]
    return out
