"""Every decay method on one free-decay record, the model chosen for it, and the method to trust.

``analyze_decay(x, fs)`` takes a record that starts at the release. It block-averages it to
about SAMPLES_PER_PERIOD samples per period (frequency and damping unchanged, segment.py), then:

1. **start**: the matrix pencil's strongest mode inside the spectral peak region (spectrum.py);
2. **model** (decay.Structure, fitted by decay.fit_structure): one damped mode plus offset;
   then, each kept only if it lowers the Bayesian information criterion (BIC), a linear or
   quadratic drift of the baseline, a sustained oscillation (a limit cycle the decay settles
   into), and further damped modes (a displacer seen by the piston's probe), started from
   what the fit leaves;
3. **noise** (noise.py): an AR model of the residuals (order by AIC, kept only when the
   Ljung-Box test says they are not white), then the model refitted on prewhitened data
   (generalised least squares), twice; its standard errors are those of GLS (or Newey-West
   when even the whitened residuals are not white);
4. **cross-checks**: the matrix pencil (on the prewhitened record, with its Cramer-Rao bound
   under the same noise model) and the spectral peak region; log decrement, Hilbert (FREEVIB,
   only where it applies: six periods, light damping) and half-power are reported for
   comparison but never chosen while least squares converged, since their errors do not
   include their biases.

The choice: ``least_squares`` when it converged with a damping ratio and its damped frequency
lies in the spectrum's peak region; when the pencil disagrees beyond 5 combined standard
errors, a warning says so and the standard errors are widened to cover the disagreement.
Otherwise the pencil, then Hilbert, log decrement, half-power, under the same two tests, with
a warning that the chosen method's error does not include its bias.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from fpse_lab.analysis.decay import (
    LogDecrement, Structure, StructuredFit, fit_structure, log_decrement,
)
from fpse_lab.analysis.hilbert import Backbone, freevib
from fpse_lab.analysis.modal import ModeEstimate, NotIdentifiable
from fpse_lab.analysis.noise import NoiseModel, fit_ar, white, whiten
from fpse_lab.analysis.segment import block_gain, block_means
from fpse_lab.analysis.spectrum import (
    HalfPower, Peak, Pencil, half_power, matrix_pencil, noise_std, spectral_peak,
)

METHODS = ("least_squares", "log_decrement", "hilbert", "half_power", "matrix_pencil")
HONEST = ("least_squares", "matrix_pencil")  # errors from the model and the noise model
SAMPLES_PER_PERIOD = 24  # after block averaging (the variance grows by < 0.3 %)
MAX_BASELINE_ORDER = 2
DISAGREE_Z = 5.0  # combined standard errors beyond which two honest methods disagree


@dataclass(frozen=True)
class DecayAnalysis:
    """Every method's result on one decay record (``None`` where it did not run, with the
    reason in ``errors``), the model, the noise model, the chosen method and why."""

    sample_rate_hz: float  # of the block-averaged record the methods saw
    n_samples: int
    noise: NoiseModel
    time_offset_s: float  # of that record's first sample after the first input sample
    peak: Peak
    peak_region_hz: tuple[float, float]
    fit: StructuredFit | None
    log_decrement: LogDecrement | None
    backbone: Backbone | None
    half_power: HalfPower | None
    pencil: Pencil | None
    errors: dict = field(default_factory=dict)
    method: str = ""
    reason: str = ""
    chosen: ModeEstimate | None = None  # the chosen method's estimate, its errors widened if needed
    warnings: tuple[str, ...] = ()
    candidates: tuple[dict, ...] = ()  # every model tried: structure, BIC
    block: int = 1  # raw samples per sample of the analysed record

    @property
    def raw_fit(self) -> StructuredFit | None:
        """``fit`` as the model of the raw samples (amplitudes without the block-mean gain)."""
        if self.fit is None:
            return None
        return unaveraged(self.fit, self.block, 1 / (self.sample_rate_hz * self.block))

    @property
    def noise_std(self) -> float:
        return self.noise.std

    @property
    def primary(self) -> int:
        """Index of the fit's main mode (see ``primary_mode``)."""
        return primary_mode(self.fit, self.n_samples / self.sample_rate_hz)

    def mode(self, method: str) -> ModeEstimate | None:
        if method == "least_squares":
            return self.fit.mode(self.primary) if self.fit else None
        if method == "log_decrement":
            return self.log_decrement.mode if self.log_decrement else None
        if method == "hilbert":
            return self.backbone.mode if self.backbone else None
        if method == "half_power":
            return self.half_power.mode if self.half_power else None
        if method == "matrix_pencil":
            return self.pencil.modes[0].mode if self.pencil else None
        raise KeyError(method)


def analyze_decay(x: np.ndarray, sample_rate_hz: float, *, noise: float | None = None,
                  frequency_hz: float | None = None, max_modes: int = 3,
                  limit_cycle: bool = True) -> DecayAnalysis:
    """All methods on one NaN-free free decay ``x`` that starts at the release, and the choice.

    ``noise`` is a first guess of the white-noise std of ``x`` (it sets thresholds only; the
    noise model comes from the residuals); ``frequency_hz`` a rough damped frequency (default:
    the spectral peak). ``limit_cycle`` allows a sustained oscillation in the model.
    Raises NotIdentifiable if not even a spectral peak can be found.
    """
    x = np.asarray(x, dtype=float)
    if noise is None or not math.isfinite(noise) or noise <= 0:
        noise = noise_std(x, 0.0, sample_rate_hz)
    if frequency_hz is None:
        frequency_hz = spectral_peak(x, sample_rate_hz, noise).freq_hz
    k = averaging_block(sample_rate_hz, frequency_hz)
    y, fs, noise = block_means(x, k), sample_rate_hz / k, noise / math.sqrt(k)
    peak = spectral_peak(y, fs, noise)
    region = peak_region(y, fs, peak)
    errors: dict[str, str] = {}
    warns: list[str] = []

    def attempt(name, fn, *args, **kw):
        try:
            return fn(*args, **kw)
        except (NotIdentifiable, np.linalg.LinAlgError, ValueError) as exc:
            errors[name] = str(exc)
            return None

    t = np.arange(y.size) / fs
    start_pencil = attempt("matrix_pencil", matrix_pencil, y, fs, noise, peak.freq_hz, max_modes=max_modes)
    fit, candidates = None, []
    try:
        fit, candidates = _select_model(t, y, fs, peak, region, start_pencil, noise, max_modes, limit_cycle)
    except NotIdentifiable as exc:
        errors["least_squares"] = str(exc)
    model_noise = fit.noise if fit is not None else white(noise)
    pencil = start_pencil
    if fit is not None and not model_noise.white:  # the pencil again, on the prewhitened record
        pencil = attempt("matrix_pencil", _whitened_pencil, y, fs, model_noise, peak.freq_hz, max_modes)
    ld = attempt("log_decrement", log_decrement, y, fs, model_noise.std, peak.freq_hz)
    bb = None
    if fit is not None:
        main = fit.mode(primary_mode(fit, t[-1]))
        if main.zeta < 0.2 and main.fd_hz * t[-1] >= 6:
            clean = y - _others(fit, t)
            bb = attempt("hilbert", freevib, clean, fs, model_noise.std, main.fd_hz)
        else:
            errors["hilbert"] = (f"not run: FREEVIB needs six periods and zeta below 0.2 "
                                 f"(zeta {main.zeta:.3g}, {main.fd_hz * t[-1]:.1f} periods)")
    else:
        bb = attempt("hilbert", freevib, y - np.median(y), fs, model_noise.std, peak.freq_hz)
    hp = attempt("half_power", half_power, y, fs, model_noise.std)
    offset = (k - 1) / (2 * sample_rate_hz)
    result = DecayAnalysis(fs, y.size, model_noise, offset, peak, region, fit, ld, bb, hp, pencil, errors,
                           candidates=tuple(candidates), block=k)
    method, reason, chosen, more = _choose(result)
    return replace(result, method=method, reason=reason, chosen=chosen, warnings=tuple(warns + more))


def unaveraged(fit, k: int, dt: float):
    """``fit`` (of means of k samples dt apart) as the model of the samples themselves: each
    exponential exp(s t) has its block-mean gain mean_j exp(s (j - (k-1)/2) dt) divided out."""
    from dataclasses import replace as _replace

    st = fit.structure
    beta = fit.beta.copy()
    nb = st.baseline_order + 1
    poles = [complex(-fit.theta[2 * i], fit.theta[2 * i + 1]) for i in range(st.n_modes)]
    if st.sustained:
        poles.append(complex(0.0, fit.theta[2 * st.n_modes]))
    for i, s in enumerate(poles):
        g = block_gain(s, k, dt)
        c = complex(beta[nb + 2 * i], -beta[nb + 2 * i + 1]) / g
        beta[nb + 2 * i], beta[nb + 2 * i + 1] = c.real, -c.imag
    return _replace(fit, beta=beta)


def _refine_release(y: np.ndarray, lo: int, hi: int, fit_from: int, period: float, f_hz: float, fs: float,
                    seg: Segment) -> int:
    """The release in y[lo:hi] (``segment.release_changepoint``), the free decay fitted on up to
    eight periods from ``fit_from`` on (one mode plus offset) and extrapolated back."""
    stop = int(min(y.size, fit_from + 8 * period))
    if stop - fit_from < max(8, period) or hi - lo < 3:
        return fit_from if hi <= lo else lo
    t = (np.arange(fit_from, stop) - fit_from) / fs
    sigma0 = max(-seg.rate_per_s, 0.01 * 2 * math.pi * f_hz)
    try:
        fit = fit_structure(t, y[fit_from:stop], [sigma0, 2 * math.pi * f_hz], Structure(0, 1, False))
    except (NotIdentifiable, np.linalg.LinAlgError):
        return hi
    tw = (np.arange(lo, hi) - fit_from) / fs
    noise = float(np.std(fit.residual))
    return release_changepoint(y, lo, hi, fit.predict(tw), noise)


def averaging_block(sample_rate_hz: float, frequency_hz: float) -> int:
    """Raw samples per block for about SAMPLES_PER_PERIOD blocks per period."""
    return max(1, int(sample_rate_hz // (SAMPLES_PER_PERIOD * frequency_hz))) if frequency_hz > 0 else 1


def peak_region(y: np.ndarray, fs: float, peak: Peak) -> tuple[float, float]:
    """The frequencies around the spectral peak where the periodogram stays above a tenth of
    the peak's, widened by two bins: where the main mode's damped frequency must lie."""
    P = np.abs(np.fft.rfft(y - y.mean())) ** 2
    f = np.fft.rfftfreq(y.size, 1 / fs)
    k = int(np.clip(round(peak.freq_hz / peak.resolution_hz), 1, P.size - 1))
    level = P[k] / 10
    lo = k
    while lo > 1 and P[lo - 1] >= level:
        lo -= 1
    hi = k
    while hi < P.size - 1 and P[hi + 1] >= level:
        hi += 1
    df = f[1]
    return float(max(0.0, f[lo] - 2 * df)), float(f[hi] + 2 * df)


def _in_region(m: ModeEstimate, region) -> bool:
    return region[0] <= m.fd_hz <= region[1]


def _select_model(t, y, fs, peak: Peak, region, pencil: Pencil | None, noise: float, max_modes: int,
                  limit_cycle: bool) -> tuple[StructuredFit, list[dict]]:
    """The model with the lowest BIC (see the module docstring), fitted under its noise model."""
    starts = []
    if pencil is not None:
        starts += [(m.mode.sigma_per_s, 2 * math.pi * m.mode.fd_hz) for m in pencil.modes
                   if _in_region(m.mode, region)][:1]
    omega0 = 2 * math.pi * peak.freq_hz
    starts.append((0.05 * omega0 if not starts else starts[0][0], omega0))
    best = None
    for s in starts:
        f = _try(t, y, list(s), Structure(0, 1, False), None, t[-1])
        if f is not None and (best is None or f.whitened_rss < best.whitened_rss):
            best = f
    if best is None:
        raise NotIdentifiable("least squares: no start converged to an oscillating mode")
    tried: list[dict] = []
    noise_model = None  # forward selection under white noise ...

    def consider(current: StructuredFit, st: Structure, theta0) -> StructuredFit:
        f = _try(t, y, theta0, st, noise_model, t[-1])
        tried.append({"structure": st.describe(), "noise": "white" if noise_model is None else noise_model.describe(),
                      "bic": f.bic if f is not None else None})
        return f if f is not None and f.bic < current.bic else current

    tried.append({"structure": best.structure.describe(), "noise": "white", "bic": best.bic})
    for order in range(1, MAX_BASELINE_ORDER + 1):
        new = consider(best, replace(best.structure, baseline_order=order), best.theta)
        if new is best:
            break
        best = new
    while best.structure.n_modes < max_modes:
        st = replace(best.structure, n_modes=best.structure.n_modes + 1)
        k = 2 * best.structure.n_modes
        om = best.theta[1:k:2]
        cands = _residual_modes(t, best, fs, noise)
        if pencil is not None:
            cands += [(m.mode.sigma_per_s, 2 * math.pi * m.mode.fd_hz) for m in pencil.modes[1:]]
        cands = _distinct(cands, om)[:2]
        better = best
        for c in cands:
            f = consider(best, st, np.concatenate([best.theta[:k], c, best.theta[k:]]))
            if f.bic < better.bic:
                better = f
        if better is best:
            break
        best = better
    if limit_cycle:
        main = best.mode(primary_mode(best, t[-1]))
        if main.zeta > 0:
            wn = 2 * math.pi * main.fn_hz
            f = consider(best, replace(best.structure, sustained=True), np.append(best.theta, wn))
            if f is not best and region[0] <= f.omega_lc()[0] / (2 * math.pi) <= region[1]:
                best = f  # a limit cycle of the mode oscillates in its spectral peak
    if limit_cycle and not best.structure.sustained and best.structure.n_modes > 1:
        # a second damped mode that neither decays nor grows is the limit cycle
        main, k = primary_mode(best, t[-1]), 2 * best.structure.n_modes
        for i in range(best.structure.n_modes):
            if i != main and abs(best.theta[2 * i]) * t[-1] < 1.0:
                st = replace(best.structure, n_modes=best.structure.n_modes - 1, sustained=True)
                theta0 = np.append(np.delete(best.theta[:k], [2 * i, 2 * i + 1]), best.theta[2 * i + 1])
                best = consider(best, st, theta0)
                break
    # ... then the noise model of what is left, and backward elimination under it: coloured
    # noise looks like structure to a white-noise criterion
    noise_model = fit_ar(best.residual, best.structure.n_params)
    if not noise_model.white:
        best = _try(t, y, best.theta, best.structure, noise_model, t[-1]) or best
        while True:
            smaller = [s_t for s_t in _reductions(best, t[-1]) if s_t is not None]
            better = best
            for st, theta0 in smaller:
                f = consider(best, st, theta0)
                if f.bic < better.bic:
                    better = f
            if better is best:
                break
            best = better
    for _ in range(2):  # the noise model of the chosen model's residual, and the fit under it
        noise_model = fit_ar(best.residual, best.structure.n_params)
        if noise_model.white and best.noise.white:
            break
        best = _try(t, y, best.theta, best.structure, noise_model, t[-1]) or best
    return best, tried


def _distinct(cands: list[tuple[float, float]], omegas: np.ndarray) -> list[tuple[float, float]]:
    """Starting (sigma, omega) pairs more than 5 % in frequency from each other and from ``omegas``."""
    out: list[tuple[float, float]] = []
    for c in cands:
        taken = np.concatenate([omegas, [o[1] for o in out]])
        if c[1] > 0 and not np.any(np.abs(c[1] - taken) < 0.05 * max(c[1], 1e-12)):
            out.append(c)
    return out


def _reductions(fit: StructuredFit, duration: float) -> list[tuple[Structure, np.ndarray]]:
    """The structures one step smaller than ``fit``'s (no limit cycle, a lower baseline order,
    one damped mode fewer but the main one), with their starting theta."""
    st, th = fit.structure, fit.theta
    out = []
    k = 2 * st.n_modes
    if st.sustained:
        out.append((replace(st, sustained=False), th[:k]))
    if st.baseline_order > 0:
        out.append((replace(st, baseline_order=st.baseline_order - 1), th))
    main = primary_mode(fit, duration)
    for i in range(st.n_modes):
        if i != main and st.n_modes > 1:
            out.append((replace(st, n_modes=st.n_modes - 1), np.delete(th, [2 * i, 2 * i + 1])))
    return out


def _try(t, y, theta0, st: Structure, noise, duration) -> StructuredFit | None:
    """A fit whose main mode oscillates (``_oscillates``), or None."""
    try:
        fit = fit_structure(t, y, theta0, st, noise)
    except (NotIdentifiable, np.linalg.LinAlgError, ValueError):
        return None
    return fit if _oscillates(fit.mode(primary_mode(fit, duration)), duration) else None


def _oscillates(m: ModeEstimate, duration: float) -> bool:
    """A mode the record determines as an oscillation: zeta below 0.9, at least one damped cycle
    in the record, and a damped frequency known to 20 %."""
    return -0.9 < m.zeta < 0.9 and m.fd_hz * duration >= 1 and m.fd_stderr_hz < 0.2 * m.fd_hz


def primary_mode(fit: StructuredFit, duration: float) -> int:
    """The oscillating damped mode with the largest rms over the record. Other components may
    be anything that improves the fit (an overdamped displacer is a pair of real exponentials,
    the zeta -> 1 limit of the model); they are nuisance terms."""
    t = np.linspace(0.0, duration, 512)
    rms = []
    for i in range(fit.structure.n_modes):
        m = fit.mode(i)
        amp = fit.amplitude(i)[0]
        rms.append(math.sqrt(np.mean((amp * np.exp(-m.sigma_per_s * t)) ** 2)) if _oscillates(m, duration) else -1.0)
    return int(np.argmax(rms))


def _others(fit: StructuredFit, t: np.ndarray) -> np.ndarray:
    """The fitted model without its main mode: baseline, other modes, limit cycle."""
    st = fit.structure
    i = primary_mode(fit, t[-1])
    beta = fit.beta.copy()
    j = st.baseline_order + 1 + 2 * i
    beta[j:j + 2] = 0.0
    return fit.terms(t).basis() @ beta


def _residual_modes(t, fit: StructuredFit, fs: float, noise: float) -> list[tuple[float, float]]:
    """Starts for one more mode from what the fit leaves: the residual's spectral peak below
    fs / 8 with the main mode's damping ratio, and the residual's strongest matrix-pencil mode
    (order 3: one mode and the offset, significant or not)."""
    main = fit.mode(primary_mode(fit, t[-1]))
    residual = fit.residual
    starts = []
    try:
        w = 2 * math.pi * spectral_peak(residual, fs, noise, max_hz=fs / 8).freq_hz
        starts.append((abs(main.zeta) * w, w))
        pencil = matrix_pencil(residual, fs, noise, main.fd_hz, max_modes=1, order=3)
        starts += [(m.mode.sigma_per_s, 2 * math.pi * m.mode.fd_hz) for m in pencil.modes]
    except (NotIdentifiable, np.linalg.LinAlgError):
        pass
    return starts


def _whitened_pencil(y, fs, noise: NoiseModel, fd_hint: float, max_modes: int) -> Pencil:
    """The matrix pencil on the prewhitened record: an AR filter maps every exponential onto
    itself (times a constant) and the noise onto white innovations, so the pencil's poles are
    those of the record and its Cramer-Rao bound is that of white noise of the innovation std."""
    return matrix_pencil(whiten(y, noise)[noise.order:], fs, noise.innovation_std, fd_hint, max_modes=max_modes)


WHAT = {
    "least_squares": "maximum-likelihood (generalised least squares) fit of {model}",
    "matrix_pencil": "matrix pencil (Hua & Sarkar), errors its Cramer-Rao bound",
    "hilbert": "Hilbert envelope (FREEVIB)",
    "log_decrement": "log decrement over all usable peaks",
    "half_power": "half-power bandwidth",
}


def _choose(a: DecayAnalysis) -> tuple[str, str, ModeEstimate, list[str]]:
    """The method to trust, why, its estimate (errors widened where honest methods disagree)
    and warnings. A candidate needs a damping ratio (finite stderr, 0 < zeta < 0.9) whose damped
    frequency lies in the spectrum's peak region."""
    why_not, warns = [], []
    lo, hi = a.peak_region_hz
    for name in ("least_squares", "matrix_pencil", "hilbert", "log_decrement", "half_power"):
        m = a.mode(name)
        if m is None:
            why_not.append(f"{name} did not run ({a.errors.get(name, 'no result')})")
            continue
        if not (math.isfinite(m.zeta_stderr) and 0 < m.zeta < 0.9):
            why_not.append(f"{name} gave no damping ratio (zeta {m.zeta:.3g})")
            continue
        if not lo <= m.fd_hz <= hi:
            why_not.append(f"{name}'s f_d {m.fd_hz:.4g} Hz lies outside the spectral peak ({lo:.4g}-{hi:.4g} Hz)")
            continue
        what = WHAT[name].format(model=a.fit.structure.describe() if a.fit else "")
        if name == "least_squares":
            noise = a.fit.noise
            what += (f" in {noise.describe()} noise" + (" (prewhitened)" if not noise.white else "")
                     + (", Newey-West errors" if a.fit.covariance_kind == "newey_west" else ""))
        else:
            if why_not:
                what += ", because " + "; ".join(why_not)
            if name not in HONEST:
                warns.append(f"{name} was chosen; its standard error does not include its bias")
        chosen = m
        for other in HONEST:
            o = a.mode(other)
            if other == name or o is None or not math.isfinite(o.zeta_stderr):
                continue
            widened, note = _cross_check(chosen, o, name, other)
            if note:
                warns.append(note)
                chosen = widened
        return name, what, chosen, warns
    raise NotIdentifiable("no method gave a damping ratio: " + "; ".join(why_not))


def _cross_check(m: ModeEstimate, o: ModeEstimate, name: str, other: str) -> tuple[ModeEstimate, str]:
    """``m`` with its errors widened to cover the difference to ``o`` when the two differ by
    more than DISAGREE_Z combined standard errors, and the warning; else (m, "")."""
    out, notes = {}, []
    for key, se_key, label in (("zeta", "zeta_stderr", "zeta"), ("fn_hz", "fn_stderr_hz", "f_n")):
        d = getattr(m, key) - getattr(o, key)
        se = math.hypot(getattr(m, se_key), getattr(o, se_key))
        if se > 0 and abs(d) > DISAGREE_Z * se:
            notes.append(f"{label} {getattr(m, key):.5g} vs {getattr(o, key):.5g} ({abs(d) / se:.1f} sigma)")
            out[se_key] = math.hypot(getattr(m, se_key), d / 2)
    if not notes:
        return m, ""
    if "fn_stderr_hz" in out:
        out["fd_stderr_hz"] = math.hypot(m.fd_stderr_hz, out["fn_stderr_hz"])
    return replace(m, **out), (f"{name} and {other} disagree: {'; '.join(notes)}; the standard error "
                               f"is widened to cover the difference")
