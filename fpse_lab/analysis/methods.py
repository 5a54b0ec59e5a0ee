"""Every decay method on one free-decay record, the model chosen for it, and the method to trust.

``analyze_decay(x, fs)`` takes a record that starts at the release. It block-averages it to
about SAMPLES_PER_PERIOD samples per period (frequency and damping unchanged, segment.py), then:

1. **first fit**: one damped mode, an offset and a linear drift (decay.fit_structure), started
   from the caller's estimate, the spectral peak with the energy's decay time, or the matrix
   pencil;
2. **model** (``_select_model``): in rounds, until nothing changes (usually one or two):

   * the noise model (noise.py): an AR model of the fit's residual (order by the BIC), with the
     model's Jacobian and every candidate component projected out first so that a limit
     cycle, a drift or a better fit is not taken for coloured noise;
   * one Gauss-Newton step under that noise model gives the whitened Jacobian J_w, the
     residual orthogonal to it and the generalised least-squares covariance;
   * every optional component in the model (the drift's top Legendre order, a sustained
     oscillation, a further damped mode) is **kept** only if its Wald statistic exceeds the
     threshold, and every candidate (the next drift order; a limit cycle at the residual's
     spectral peak inside the decay's peak region; a damped mode at the residual's strongest
     mode) is **added** only if its score (Lagrange-multiplier) statistic does: the residual's
     projection on the candidate's columns made orthogonal to J_w, so that what the decay's
     own amplitude, phase, damping and frequency can absorb does not count (a heavily damped
     decay that is over in a few periods looks like a drift, a limit cycle or a second mode
     there: only what the decay cannot explain is evidence for them). The threshold is the
     chi-square quantile at TEST_ALPHA (LIMIT_CYCLE_MODEL_ALPHA for a limit cycle; the regime
     calls it one only at LIMIT_CYCLE_ALPHA) divided by the number of independent frequencies
     searched (record length x width searched), so the false-alarm rate per test is that
     whatever the sampling (block averaging changes neither statistic);
   * a limit cycle is added before a further damped mode (it is the narrower hypothesis), at
     most one component is added and one dropped per round, and the model is refitted from
     the previous one (warm start) under the new noise model.

   The limit cycle's amplitude and frequency are determined by the whole record (mostly the
   part after the decay has died, which is long), the drift by the whole record, and the decay
   by the joint fit: its covariance includes their correlation, so where the data cannot tell
   them apart the decay's standard error is large, not its error;
3. **covariance**: generalised least squares (widened to Newey-West's when even the whitened
   residual is not white, noise.py; an AR noise model that would put less noise at the
   decay's frequency than white noise is not used);
4. **cross-checks**: the matrix pencil (on the prewhitened record when the noise is coloured;
   its error the Cramer-Rao bound at its estimate under the fitted model) and the spectral
   peak region; log decrement, Hilbert (FREEVIB, only where it applies: six periods, light
   damping) and half-power on the record without the fitted nuisance components, reported for
   comparison but never chosen while least squares converged, since their errors do not
   include their biases.

The choice: ``least_squares`` when it converged with a damping ratio, its damped frequency
lies in the spectrum's peak region and the record holds a full cycle of it; when the pencil
disagrees beyond DISAGREE_Z combined standard errors, a warning says so and the standard errors
are widened to cover the disagreement. Otherwise the pencil, then Hilbert, log decrement,
half-power, under the same tests, with a warning that the chosen method's error does not
include its bias.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace

import numpy as np

from fpse_lab.analysis.crb import cramer_rao_bound
from fpse_lab.analysis.decay import (
    DampedSinusoid, LogDecrement, Structure, StructuredFit, fit_structure, legendre_basis, log_decrement,
)
from fpse_lab.analysis.dsp import chi2_isf, chi2_logsf, chi2_sf, detrended, median
from fpse_lab.analysis.hilbert import Backbone, freevib
from fpse_lab.analysis.modal import ModeEstimate, NotIdentifiable
from fpse_lab.analysis.noise import NoiseModel, block_mean_noise, fit_ar, plainly_white, white, whiten
from fpse_lab.analysis.segment import block_gain, block_means
from fpse_lab.analysis.spectrum import (
    HalfPower, Peak, Pencil, PencilMode, half_power, loud_part, matrix_pencil, noise_std, spectral_peak,
)

METHODS = ("least_squares", "log_decrement", "hilbert", "half_power", "matrix_pencil")
HONEST = ("least_squares", "matrix_pencil")  # errors from the model and the noise model
SAMPLES_PER_PERIOD = 24  # after block averaging (the variance grows by < 0.3 %)
MAX_BASELINE_ORDER = 2
DISAGREE_Z = 5.0  # combined standard errors beyond which two honest methods disagree
TEST_ALPHA = 1e-3  # false-alarm probability of each test that adds or keeps a component ...
LIMIT_CYCLE_ALPHA = 1e-5  # a limit cycle changes the regime: over a run of a hundred plucks and
                          # several tests each, none should be called one from noise; ...
LIMIT_CYCLE_MODEL_ALPHA = 1e-2  # ... but it enters the model already at this level: a cycle at the
                                # decay's own frequency is nearly degenerate with it, and a decay's
                                # error without a cycle the data hint at would be far too small
MAX_ROUNDS = 5
FD_SPREAD = 0.2  # a mode's damped frequency must be known to this fraction of itself ...
# ... and a decay's beside a limit cycle to this (about three standard errors from zero): the
# cycle carries the record's frequency, and a heavy decay over in a period at 20 dB has its
# own frequency to 25-30 % only (zeta 0.5 at 24 Hz in AR(1) noise: its Cramer-Rao error is
# 10 % at the truth, 28 % at a fit of zeta 0.67), so that the model with the cycle was
# refused and the cycle left in the residual
SUSTAINED_FD_SPREAD = 0.34
SAMPLE_NOISE_SAMPLES = 2048  # the input samples whose residual gives the block means' noise (_sample_noise)
KEEP_TESTS = ("wald", "likelihood_ratio")  # the tests that keep a component in the model
BELOW_NOISE = 3.0  # a decay starts at least this many noise std above it (else it is none)


@dataclass(frozen=True)
class ComponentTest:
    """One test of the model selection: whether ``component`` is added (``score``) or kept
    (``wald``); chi-square ``statistic`` with ``dof`` degrees of freedom against ``threshold``
    (TEST_ALPHA over ``searched`` independent frequencies)."""

    component: str
    kind: str
    statistic: float
    dof: int
    searched: float
    threshold: float
    passed: bool
    round: int
    calibration: float = 1.0  # the statistic is divided by it: the local noise over the noise model's

    @property
    def p_value(self) -> float:
        return min(1.0, self.searched * chi2_sf(self.statistic, self.dof))

    def as_dict(self) -> dict:
        from fpse_lab.jsonio import finite_or_none as f
        return {"component": self.component, "test": self.kind, "statistic": f(round(self.statistic, 2)),
                "dof": self.dof, "threshold": f(round(self.threshold, 2)), "p_value": f(float(f"{self.p_value:.3g}")),
                "passed": self.passed}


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
    candidates: tuple[dict, ...] = ()  # every model fitted: structure, noise, BIC
    block: int = 1  # raw samples per sample of the analysed record
    tests: tuple[ComponentTest, ...] = ()
    model: "DecayModel | None" = None  # the record and its model, for ``with_secondary``
    secondary: bool = True  # whether the methods other than least squares ran
    max_modes: int = 3

    @functools.cached_property  # made once: the JSON asks for it many times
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
        """Index of the fit's reported mode (see ``reported_mode``)."""
        return reported_mode(self.fit, self.n_samples / self.sample_rate_hz, self.peak_region_hz)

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


@dataclass(frozen=True)
class DecayModel:
    """The model of one decay record (``decay_model``): the record block-averaged by ``block``
    raw samples to ``sample_rate_hz``, its spectral peak and peak region, the fit (None if no
    fit converged, with the reason), every model fitted and the tests of the selection."""

    y: np.ndarray
    sample_rate_hz: float
    block: int
    noise_guess: float  # white-noise std of y, the first guess
    peak: Peak
    peak_region_hz: tuple[float, float]
    fit: StructuredFit | None
    fitted: tuple[dict, ...] = ()
    tests: tuple[ComponentTest, ...] = ()
    error: str = ""

    @property
    def raw_fit(self) -> StructuredFit | None:
        """The fit as the model of the input samples (t = 0 at the first block's centre)."""
        if self.fit is None:
            return None
        return unaveraged(self.fit, self.block, 1 / (self.sample_rate_hz * self.block))


def decay_model(x: np.ndarray, sample_rate_hz: float, *, noise: float | None = None,
                frequency_hz: float | None = None, max_modes: int = 3, limit_cycle: bool = True,
                start: "tuple[float, float] | StructuredFit | DecayModel | None" = None,
                rounds: int | None = None) -> DecayModel:
    """The model of the NaN-free free decay ``x`` (see the module docstring, steps 1-3), on
    ``x`` block-averaged to about SAMPLES_PER_PERIOD samples per period. ``start``: a first
    estimate (sigma [1/s], omega_d [rad/s]) of the main mode, or a fit of another record of the
    same decay (its structure, nonlinear parameters and noise model are the first model then),
    or the ``DecayModel`` of this very record (``x`` is then not read again: its selection goes
    on; ``refit_model`` fits a model to another record without selecting).
    ``rounds`` limits the rounds of the selection (0: the first model only; default MAX_ROUNDS).
    Raises NotIdentifiable if not even a spectral peak can be found."""
    if isinstance(start, DecayModel):  # a model of this very record: its selection goes on
        dm = start
        y, fs, k, noise, peak, region = dm.y, dm.sample_rate_hz, dm.block, dm.noise_guess, dm.peak, dm.peak_region_hz
        t = np.arange(y.size) / fs
        fit, fitted, tests = _select_model(t, y, fs, peak, region, noise, max_modes, limit_cycle, dm.fit,
                                           MAX_ROUNDS if rounds is None else rounds, fitted=dm.fit)
        return DecayModel(y, fs, k, noise, peak, region, fit, dm.fitted + tuple(fitted[1:]), tuple(tests))
    x = np.asarray(x, dtype=float)
    if noise is None or not math.isfinite(noise) or noise <= 0:
        noise = noise_std(x, 0.0, sample_rate_hz)
    if frequency_hz is None:
        frequency_hz = spectral_peak(x, sample_rate_hz, noise, stderr=False).freq_hz
    k = averaging_block(sample_rate_hz, frequency_hz)
    y, fs, noise = block_means(x, k), sample_rate_hz / k, noise / math.sqrt(k)
    peak, region = _peak(y, fs, noise, stderr=False)  # its stderr where it is reported (``_analysis``)
    t = np.arange(y.size) / fs
    try:
        fit, fitted, tests = _select_model(t, y, fs, peak, region, noise, max_modes, limit_cycle, start,
                                           MAX_ROUNDS if rounds is None else rounds)
    except NotIdentifiable as exc:
        return DecayModel(y, fs, k, noise, peak, region, None, error=str(exc))
    return DecayModel(y, fs, k, noise, peak, region, fit, tuple(fitted), tuple(tests))


# log_decrement (the thesis's method, a few ms) runs on every decay; these on the best-determined one only
SECONDARY = ("matrix_pencil", "hilbert", "half_power")
REFIT_STEPS = 2
NOT_RUN = "not run: least squares held (the other methods run on the best-determined decay)"


def refit_model(dm: DecayModel, x: np.ndarray) -> DecayModel:
    """``dm``'s model fitted again to ``x``, another record of the same decay at the same rate
    (the release found again): the same block averaging, structure and noise model, the
    spectral peak and its region of ``x`` (the first model's record may start after a heavily
    damped decay is over, its peak a noise bin); no selection. Its ``fit`` is None (and
    ``error`` says why) if it fails."""
    k, fs = dm.block, dm.sample_rate_hz
    y = block_means(np.asarray(x, dtype=float), k)
    peak, region = _peak(y, fs, dm.noise_guess, stderr=False)
    t = np.arange(y.size) / fs
    start = dm.fit
    # two steps from the model of the same decay on a slightly shorter record: its minimum,
    # to far within the errors (the step after them moves by a small fraction of one)
    fit = _try(t, y, start.theta, start.structure, None if start.noise.white else start.noise, t[-1], region,
               max_steps=REFIT_STEPS) if start is not None and y.size > start.structure.n_params else None
    if fit is None:
        return DecayModel(y, fs, k, dm.noise_guess, peak, region, None, error="least squares: the refit did not converge")
    return DecayModel(y, fs, k, dm.noise_guess, peak, region, fit, (_described(fit),))


def analyze_decay(x: np.ndarray, sample_rate_hz: float, *, noise: float | None = None,
                  frequency_hz: float | None = None, max_modes: int = 3,
                  limit_cycle: bool = True, start: tuple[float, float] | StructuredFit | None = None,
                  model: DecayModel | None = None, secondary: bool = True) -> DecayAnalysis:
    """All methods on one NaN-free free decay ``x`` that starts at the release, and the choice.

    ``noise`` is a first guess of the white-noise std of ``x`` (it sets thresholds only; the
    noise model comes from the residuals); ``frequency_hz`` a rough damped frequency (default:
    the spectral peak); ``start`` a first estimate of the model (see ``decay_model``), ``model``
    the model of this very record if it was made already. ``limit_cycle`` allows a sustained
    oscillation in the model. ``secondary`` False runs the methods other than least squares
    only if least squares is not chosen (``with_secondary`` adds them later).
    Raises NotIdentifiable if not even a spectral peak can be found.
    """
    dm = model if model is not None else decay_model(
        x, sample_rate_hz, noise=noise, frequency_hz=frequency_hz, max_modes=max_modes, limit_cycle=limit_cycle,
        start=start)
    dm = _sample_noise(dm, x)
    if not secondary:
        try:
            a = _analysis(dm, max_modes, False)
            if a.method == "least_squares":
                return a
        except NotIdentifiable:
            pass
    return _analysis(dm, max_modes, True)


def _sample_noise(dm: DecayModel, x: np.ndarray) -> DecayModel:
    """``dm`` refitted under the noise its input samples ``x`` show: the AR model (BIC) of x's
    residual from dm's model, as the noise of dm's block means (``noise.block_mean_noise``).
    Averaging k samples leaves their noise nearly white, and the block means' own AR test, on
    k times fewer samples, misses the colour that is left: AR(1) noise with a 50 Hz corner at
    1 kHz, averaged to 38 Hz for a 1.59 Hz decay, is 10 % stronger at 1.59 Hz than over the
    block band and its means correlate by 0.07 at one lag; taken as white, the decay's errors
    were 12 % below the Cramer-Rao bound. From the first SAMPLE_NOISE_SAMPLES samples (an AR
    coefficient to about 0.02; the model at every sample costs more than the rest of the check).
    Unchanged where x's residual is white, where there is no averaging, or where the refit fails."""
    fit = dm.fit
    if fit is None or dm.block <= 1:
        return dm
    k, nb = dm.block, dm.y.size
    xx = np.asarray(x, dtype=float)[:min(nb * k, SAMPLE_NOISE_SAMPLES)]
    t_x = (np.arange(xx.size) - (k - 1) / 2) / (dm.sample_rate_hz * k)  # the raw fit's t = 0: the first block's centre
    e = xx - dm.raw_fit.predict(t_x)
    if plainly_white(e):
        return dm
    fine = fit_ar(e, fit.structure.n_params)
    if fine.white:
        return dm
    nm = block_mean_noise(fine, k)
    if nm.white or _same_noise(nm, fit.noise, nb):
        return dm
    t = np.arange(nb) / dm.sample_rate_hz
    new = _try(t, dm.y, fit.theta, fit.structure, nm, t[-1], dm.peak_region_hz)
    if new is None:
        return dm
    return replace(dm, fit=_degenerate_cycle(t, dm.y, new, dm.peak_region_hz), fitted=dm.fitted + (_described(new),))


def with_secondary(a: DecayAnalysis) -> DecayAnalysis:
    """``a`` with every method run (see ``analyze_decay``'s ``secondary``)."""
    return a if a.secondary or a.model is None else _analysis(a.model, a.max_modes, True)


def _analysis(dm: DecayModel, max_modes: int, secondary: bool) -> DecayAnalysis:
    y, fs, fit, region, peak, k = dm.y, dm.sample_rate_hz, dm.fit, dm.peak_region_hz, dm.peak, dm.block
    errors: dict[str, str] = {"least_squares": dm.error} if dm.error else {}

    def attempt(name, fn, *args, **kw):
        try:
            return fn(*args, **kw)
        except (NotIdentifiable, np.linalg.LinAlgError, ValueError) as exc:
            errors[name] = str(exc)
            return None

    t = np.arange(y.size) / fs
    model_noise = fit.noise if fit is not None else white(dm.noise_guess)
    pencil = ld = bb = hp = None
    secondary = secondary or fit is None
    if fit is not None:
        i_main = reported_mode(fit, t[-1], region)
        main = fit.mode(i_main)
        clean = y - _others(fit, t, region, i_main)
    else:
        main, clean = None, y - median(y)
    if secondary:
        peak = _peak(y, fs, dm.noise_guess)[0]
        pencil = attempt("matrix_pencil", _pencil, y, fs, model_noise, dm.noise_guess, peak.freq_hz, max_modes, fit, t,
                         region)
    ld = attempt("log_decrement", log_decrement, clean, fs, model_noise.std, peak.freq_hz if secondary else main.fd_hz)
    if secondary:
        if main is not None and not (main.zeta < 0.2 and main.fd_hz * t[-1] >= 6):
            errors["hilbert"] = (f"not run: FREEVIB needs six periods and zeta below 0.2 "
                                 f"(zeta {main.zeta:.3g}, {main.fd_hz * t[-1]:.1f} periods)")
        else:
            bb = attempt("hilbert", freevib, clean - median(clean), fs, model_noise.std,
                         main.fd_hz if main is not None else peak.freq_hz)
        hp = attempt("half_power", half_power, clean, fs, model_noise.std)
    else:
        errors.update({name: NOT_RUN for name in SECONDARY})
    offset = (k - 1) / (2 * fs * k)
    result = DecayAnalysis(fs, y.size, model_noise, offset, peak, region, fit, ld, bb, hp, pencil, errors,
                           candidates=dm.fitted, block=k, tests=dm.tests, model=dm, secondary=secondary,
                           max_modes=max_modes)
    method, reason, chosen, more = _choose(result)
    return replace(result, method=method, reason=reason, chosen=chosen, warnings=tuple(more))


def unaveraged(fit, k: int, dt: float):
    """``fit`` (of means of k samples dt apart) as the model of the samples themselves: each
    exponential exp(s t) has its block-mean gain mean_j exp(s (j - (k-1)/2) dt) divided out."""
    return replace(fit, beta=unaveraged_beta(fit, k, dt))


def unaveraged_beta(fit, k: int, dt: float) -> np.ndarray:
    """The linear coefficients of ``unaveraged(fit, k, dt)``."""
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
    return beta


def averaging_block(sample_rate_hz: float, frequency_hz: float) -> int:
    """Raw samples per block for about SAMPLES_PER_PERIOD blocks per period."""
    return max(1, int(sample_rate_hz // (SAMPLES_PER_PERIOD * frequency_hz))) if frequency_hz > 0 else 1


def _peak(y: np.ndarray, fs: float, noise: float, stderr: bool = True) -> tuple[Peak, tuple[float, float]]:
    """The spectral peak (above one cycle in the record) and its region of the record less its
    straight line: a drift's spectrum is strongest at the lowest bins, and a heavily damped
    decay's peak is low and broad. Of the record's loud part (``spectrum.loud_part``) where
    that is under a quarter of it: a heavily damped decay at low SNR is above the noise for a
    period or less of a record of seconds, whose periodogram is then the noise's, its highest
    bin a noise bin anywhere (a peak region of 44-48 Hz for a decay at 21 Hz)."""
    d = detrended(y)
    loud = loud_part(d, max(16, y.size // 64))
    if loud.size < d.size // 4:
        d = detrended(loud)
    peak = spectral_peak(d, fs, noise, min_hz=fs / y.size, stderr=stderr)
    return peak, peak_region(d, fs, peak)


def peak_region(y: np.ndarray, fs: float, peak: Peak) -> tuple[float, float]:
    """The frequencies around the spectral peak where the periodogram stays above a tenth of
    the peak's, widened by two bins: where the main mode's damped frequency must lie."""
    P = np.abs(np.fft.rfft(y - y.mean())) ** 2
    f = np.fft.rfftfreq(y.size, 1 / fs)
    k = int(np.clip(round(peak.freq_hz / peak.resolution_hz), 1, P.size - 1))
    level = P[k] / 10
    below = np.flatnonzero(P[:k] < level)
    lo = int(below[-1]) + 1 if below.size else 1
    above = np.flatnonzero(P[k:] < level)
    hi = k + int(above[0]) - 1 if above.size else P.size - 1
    df = f[1]
    return float(max(0.0, f[lo] - 2 * df)), float(f[hi] + 2 * df)


def _in_region(m: ModeEstimate, region, widened: bool = False) -> bool:
    """Whether the mode's damped frequency lies in the spectral peak ``region``, ``widened`` by
    the mode's own half-power bandwidth: a heavily damped decay's peak is broad and its maximum
    low, and beside a limit cycle the region is the cycle's narrow line."""
    width = abs(m.sigma_per_s) / math.pi if widened else 0.0
    return region[0] - width <= m.fd_hz <= region[1] + width


# --------------------------------------------------------------------------- model selection

def _select_model(t, y, fs, peak: Peak, region, noise: float, max_modes: int, limit_cycle: bool,
                  start, rounds: int = MAX_ROUNDS, fitted: StructuredFit | None = None,
                  ) -> tuple[StructuredFit, list[dict], list[ComponentTest]]:
    """The model (see the module docstring), fitted under its noise model; the models fitted
    and the tests of the last round. ``fitted``: the first model, already fitted to this record."""
    duration = t[-1]
    omega0 = 2 * math.pi * peak.freq_hz
    first = Structure(1 if y.size > 40 else 0, 1, False)
    fit = fitted
    if fit is not None:
        start = None
    elif isinstance(start, StructuredFit):
        # a first model only (rounds 0: another decay's, for this one's release): one step from it
        nm0 = start.noise if not start.noise.white else None
        fit = (_try(t, y, start.theta, start.structure, nm0, duration, region, iterate=False) if rounds == 0
               else None) or _try(t, y, start.theta, start.structure, nm0, duration, region)
        i = primary_mode(start, start.t_range[1] - start.t_range[0])
        start = (float(start.theta[2 * i]), float(start.theta[2 * i + 1]))
    # the main mode's start from the energy's decay: computed only where a fit starts from it
    energy_start = functools.cache(lambda: (_energy_decay_rate(y, fs, omega0), omega0))
    starts = ([start] if start is not None else []) + ([energy_start()] if fit is None else [])
    # a decay that settles into a limit cycle: one mode alone would take the cycle (it holds
    # more of the record's energy), so the first model holds both when the record's second
    # half oscillates in the peak region (the tests drop the cycle again if it is not there)
    w_tail = _tail_line(y, fs, region, noise) if limit_cycle and fit is None else None
    for s in starts:
        if fit is not None:
            break
        if w_tail is not None:
            fit = _try(t, y, [*s, w_tail], replace(first, sustained=True), None, duration, region)
        fit = fit or _try(t, y, list(s), first, None, duration, region)
    if fit is None:  # the pencil's modes as starts
        try:
            p = matrix_pencil(y, fs, noise, peak.freq_hz, max_modes=2)
            for m in p.modes:
                fit = _try(t, y, [m.mode.sigma_per_s, 2 * math.pi * m.mode.fd_hz], first, None, duration, region)
                if fit is not None:
                    break
        except (NotIdentifiable, np.linalg.LinAlgError):
            pass
    if fit is None:
        raise NotIdentifiable("least squares: no start converged to an oscillating mode")
    stray = _stray_cycle(t, y, fit, duration, region)
    if stray is not fit:
        fit = stray or _try(t, y, list(energy_start()), first, None, duration, region)
        if fit is None:
            raise NotIdentifiable("least squares: no start converged to an oscillating mode")
    fitted = [_described(fit)]
    searched = {"damped mode": max(1.0, 3 * fs / 8 * duration)}
    tests: list[ComponentTest] = []
    failed: set = set()  # (structure, noise) that did not converge or left the peak region
    dropped: dict = {}  # component -> noise model it was dropped under: not added again under it (no cycling)
    seen_noise: set = set()
    for rnd in range(1, rounds + 1):
        band = lc_band(fit.mode(primary_mode(fit, duration, region)), region, duration)
        searched["limit cycle"] = max(1.0, (band[1] - band[0]) * duration)
        cands = [c for c in _candidates(t, fit, fs, region, max_modes, limit_cycle, noise)
                 if dropped.get(c.name) != fit.noise.describe()]
        J = fit.jacobian
        nm = _noise_model(fit, J, cands)
        step = _GaussNewton(fit, J, nm)
        tests = []
        drop = None
        for name, idx, dof, which in _optional_components(fit, region):
            stat = step.wald(idx)
            thr = chi2_isf(_alpha(name) / searched.get(name, 1.0), dof)
            cal = _local_noise(step, t, fit.omega_lc()[0], nm) if name == "limit cycle" and stat > thr else 1.0
            stat /= cal
            tests.append(ComponentTest(name, "wald", stat, dof, searched.get(name, 1.0), thr, stat > thr, rnd, cal))
            if stat <= thr and (drop is None or stat / thr < drop[2]):
                drop = (name, which, stat / thr, stat, dof, thr)
        passed, best = {}, {}
        for c in cands:  # several starts of a damped mode: the one that explains most
            stat = step.score(whiten(c.columns, nm))
            if c.name == "limit cycle" and stat > chi2_isf(_alpha(c.name) / searched.get(c.name, 1.0), c.dof):
                cal = _local_noise(step, t, c.theta[0], nm)  # only where it can matter
            else:
                cal = 1.0
            stat /= cal
            if c.name not in best or stat > best[c.name][1]:
                best[c.name] = (c, stat, cal)
        for name, (c, stat, cal) in best.items():
            thr = chi2_isf(_alpha(c.name) / searched.get(c.name, 1.0), c.dof)
            tests.append(ComponentTest(c.name, "score", stat, c.dof, searched.get(c.name, 1.0), thr, stat > thr, rnd, cal))
            if stat > thr:
                passed[c.name] = (c, stat, math.log(searched.get(c.name, 1.0)) + chi2_logsf(stat, c.dof))
        st, theta = fit.structure, fit.theta
        steady = _steady_mode(fit, step, region) if limit_cycle and not st.sustained else None
        if steady is not None:  # a further mode that neither decays nor grows is the limit cycle
            i = steady
            tests.append(ComponentTest("damped mode's decay rate", "wald", step.wald([st.n_linear + 2 * i]), 1, 1.0,
                                       chi2_isf(TEST_ALPHA, 1), False, rnd))
            st = replace(st, n_modes=st.n_modes - 1, sustained=True)
            theta = np.append(np.delete(theta, [2 * i, 2 * i + 1]), theta[2 * i + 1])
            drop, passed = None, {}
        elif limit_cycle and not st.sustained and _steady_alone(fit, step, region) and "steady" not in failed:
            # the main mode neither decays nor grows, and no other mode decays: in a decay's
            # record that is the limit cycle, and the decay (fitted from late, or small beside
            # the cycle) is to be found again from the record's first periods
            i = primary_mode(fit, duration, region)
            tests.append(ComponentTest("damped mode's decay rate", "wald", step.wald([st.n_linear + 2 * i]), 1, 1.0,
                                       chi2_isf(TEST_ALPHA, 1), False, rnd))
            w_cycle = float(theta[2 * i + 1])
            theta = theta.copy()
            theta[2 * i:2 * i + 2] = energy_start()
            st, theta = replace(st, sustained=True), np.append(theta, w_cycle)
            drop, passed = None, {}
            failed.add("steady")  # once
        if drop is not None:
            st, theta = _without(st, theta, drop[0], drop[1])
            dropped[drop[0]] = nm.describe()
            if drop[0].endswith("drift"):  # not a drift order dropped and another added at once
                passed = {k: v for k, v in passed.items() if not k.endswith("drift")}
        new = None
        if "limit cycle" in passed and "damped mode" in passed:
            st, theta, new = _line_or_mode(t, y, st, theta, passed, nm, duration, region, step.s2)
        else:
            add = _preferred(passed)
            if add is not None:
                st, theta = add.extend(st, theta, drop)
        if st == fit.structure and (_same_noise(nm, fit.noise, y.size) or nm.describe() in seen_noise):
            break  # nothing changes, or only the noise model, back and forth
        seen_noise.add(fit.noise.describe())
        if (st, nm.describe()) in failed:
            break
        if new is None and st == fit.structure:  # the noise model alone: one Gauss-Newton step under it
            new = _try(t, y, step.params[st.n_linear:], st, nm, duration, region, iterate=False)
        new = new or _try(t, y, theta, st, nm, duration, region)
        if (new is not None and drop is not None and _same_noise(nm, fit.noise, y.size)
                and st.n_params < fit.structure.n_params):
            # a component dropped costs about its Wald statistic; far more, and the fit without
            # it went to another minimum (a heavy decay's mode taken by the cycle): kept. Kept
            # too when that cost, the likelihood ratio, passes the test the Wald statistic failed:
            # the Wald test is the local approximation of it, and fails where the component is
            # nearly degenerate with the decay (a small cycle at the decay's own frequency)
            rise = (new.whitened_rss - fit.whitened_rss) / step.s2
            name, dof, thr = drop[0], drop[4], drop[5]
            cal = _local_noise(step, t, fit.omega_lc()[0], nm) if name == "limit cycle" and rise > thr else 1.0
            if rise / cal > thr:
                tests.append(ComponentTest(name, "likelihood_ratio", rise / cal, dof, searched.get(name, 1.0), thr,
                                           True, rnd, cal))
            if rise > drop[3] + 3 * math.sqrt(2 * dof) + 5 or rise / cal > thr:
                new = None
        if st.sustained and not fit.structure.sustained and st.n_modes == fit.structure.n_modes:
            # the model without the cycle made its main mode a compromise with it (slower, at
            # a frequency between): the cycle also added to the first start of the main mode
            i = primary_mode(fit, duration, region)
            alt = theta.copy()
            alt[2 * i:2 * i + 2] = energy_start()
            other = _try(t, y, alt, st, nm, duration, region)
            if other is not None and (new is None or other.whitened_rss < new.whitened_rss):
                new = other
        if new is None and st != fit.structure:
            failed.add((st, nm.describe()))
            new = _try(t, y, fit.theta, fit.structure, nm, duration, region) if not _same_noise(nm, fit.noise, y.size) else None
        if new is None:
            break
        stray = _stray_cycle(t, y, new, duration, region)
        if stray is not new:
            dropped["limit cycle"] = nm.describe()
            new = stray
        if new is None:
            break
        fit = new
        fitted.append(_described(fit))
    return _degenerate_cycle(t, y, fit, region), fitted, tests


def _degenerate_cycle(t, y, fit: StructuredFit, region) -> StructuredFit:
    """``fit`` with the covariance its model has where the limit cycle oscillates at the main
    mode's natural frequency, when the fitted cycle lies within two Fourier bins of it and that
    covariance is the larger for the main mode: a cycle at the decay's own frequency is told
    from it only by the envelope's shape, and the fit's local curvature at a nearby frequency
    would claim far more than the record holds."""
    st = fit.structure
    if not st.sustained:
        return fit
    i = primary_mode(fit, t[-1], region)
    wn = 2 * math.pi * fit.mode(i).fn_hz
    if abs(fit.omega_lc()[0] - wn) > 2 * 2 * math.pi / max(t[-1], 1e-12):
        return fit
    theta = fit.theta.copy()
    theta[2 * st.n_modes] = wn
    try:
        at = fit_structure(t, y, theta, st, None if fit.noise.white else fit.noise, iterate=False)
    except (NotIdentifiable, np.linalg.LinAlgError):
        return fit
    j = st.n_linear + 2 * i
    wider = np.diag(at.cov)[j:j + 2] > np.diag(fit.cov)[j:j + 2]
    return replace(fit, cov=at.cov, local_cov=fit.cov) if wider.any() else fit


def _local_noise(step: "_GaussNewton", t: np.ndarray, w: float, nm: NoiseModel) -> float:
    """How much more noise the residual holds near angular frequency ``w`` than the noise model
    says (at least 1): the mean score statistic of sinusoids 3 to 6 Fourier bins either side,
    over its two degrees of freedom. A limit cycle's test divides by it, so that noise whose
    colour the model missed (an AR model fitted to few samples) does not pass for a line."""
    dw = 2 * math.pi / max(t[-1], 1e-12)
    nyquist = math.pi * (t.size - 1) / max(t[-1], 1e-12)
    stats = [step.score(whiten(np.column_stack([np.cos(v * t), np.sin(v * t)]), nm))
             for k in (3, 4, 5, 6) for v in (w - k * dw, w + k * dw) if 0 < v < nyquist]
    return max(1.0, float(np.mean(stats)) / 2) if stats else 1.0


def _steady_mode(fit: StructuredFit, step: "_GaussNewton", region) -> int | None:
    """A further damped mode (not the main one) inside the limit cycle's band whose decay rate is zero
    within the test (Wald, one degree of freedom, at TEST_ALPHA), or the main mode if it is the
    steady one and another mode in the band decays: its index, else None."""
    st = fit.structure
    duration = fit.t_range[1] - fit.t_range[0]
    main = primary_mode(fit, duration, region)
    band = lc_band(fit.mode(main), region, duration)
    thr = chi2_isf(TEST_ALPHA, 1)
    in_band = [band[0] <= fit.theta[2 * i + 1] / (2 * math.pi) <= band[1] for i in range(st.n_modes)]
    steady = [step.wald([st.n_linear + 2 * i]) < thr for i in range(st.n_modes)]
    for i in range(st.n_modes):
        if i != main and in_band[i] and steady[i]:
            return i
    # the main mode itself, when it is the steady one and another mode decays (fitted from
    # after the first swings of a heavy decay, the cycle is the larger of the two)
    if steady[main] and any(j != main and in_band[j] and not steady[j] and fit.theta[2 * j] > 0
                            for j in range(st.n_modes)):
        return main
    return None


def _steady_alone(fit: StructuredFit, step: "_GaussNewton", region) -> bool:
    """Whether the main mode's decay rate is zero within the test (Wald, TEST_ALPHA) and no
    other mode in the limit cycle's band decays."""
    st = fit.structure
    duration = fit.t_range[1] - fit.t_range[0]
    main = primary_mode(fit, duration, region)
    if step.wald([st.n_linear + 2 * main]) >= chi2_isf(TEST_ALPHA, 1):
        return False
    band = lc_band(fit.mode(main), region, duration)
    return not any(j != main and band[0] <= fit.theta[2 * j + 1] / (2 * math.pi) <= band[1]
                   and fit.theta[2 * j] > 0 for j in range(st.n_modes))


def _line_or_mode(t, y, st, theta, passed: dict, nm: NoiseModel, duration, region, s2: float):
    """Both a limit cycle and a further damped mode passed: each is fitted, and the mode is
    taken only if its decay rate (the one parameter more) lowers the whitened residual by more
    than a one-degree-of-freedom likelihood-ratio test at TEST_ALPHA allows; a line whose
    amplitude does not change is a limit cycle. Returns (structure, theta, fit or None)."""
    fits = {}
    for name in ("limit cycle", "damped mode"):
        s_, th = passed[name][0].extend(st, theta, None)
        fits[name] = (s_, th, _try(t, y, th, s_, nm, duration, region))
    lc, mode = fits["limit cycle"][2], fits["damped mode"][2]
    if mode is not None and (lc is None or (lc.whitened_rss - mode.whitened_rss) / s2 > chi2_isf(TEST_ALPHA, 1)):
        return fits["damped mode"]
    return fits["limit cycle"]


def _alpha(component: str) -> float:
    return LIMIT_CYCLE_MODEL_ALPHA if component == "limit cycle" else TEST_ALPHA


def limit_cycle_test(a: "DecayAnalysis") -> "ComponentTest | None":
    """The test that holds the limit cycle in ``a``'s model: the Wald test of the model that holds
    it (or the likelihood ratio that kept it when the Wald test failed), else the score test that
    just added it; None without a cycle."""
    if a.fit is None or not a.fit.structure.sustained:
        return None
    tests = [t for t in a.tests if t.component == "limit cycle"]
    tests = [t for t in tests if t.kind in KEEP_TESTS] or [t for t in tests if t.passed]
    return tests[-1] if tests else None


def limit_cycle_significant(a: "DecayAnalysis") -> bool:
    """Whether the limit cycle in ``a``'s model passes the regime's test (LIMIT_CYCLE_ALPHA, the
    look-elsewhere factor included): a weaker one stays in the model for the decay's errors."""
    test = limit_cycle_test(a)
    return test is not None and bool(test.p_value < LIMIT_CYCLE_ALPHA)


def _preferred(passed: dict) -> "_Candidate | None":
    """Of the candidates that passed their test, the one to add (a limit cycle and a damped
    mode together are decided by ``_line_or_mode``): the most significant (smallest p-value,
    the look-elsewhere factor included)."""
    if not passed:
        return None
    return min(passed.values(), key=lambda cs: cs[2])[0]


def _described(fit: StructuredFit) -> dict:
    return {"structure": fit.structure.describe(), "noise": fit.noise.describe(), "bic": fit.bic}


def _energy_decay_rate(y: np.ndarray, fs: float, omega: float) -> float:
    """A first decay rate from the first two periods: the energy of a damped mode falls as
    exp(-2 sigma t), so sigma = ln(E_1 / E_2) / (2 T) (a limit cycle or drift that follows does
    not dilute it, as it would over the whole record); at least 0.01 omega. A record shorter
    than two periods: 63 % of the energy lies before t = 1 / (2 sigma)."""
    x = (y - median(y)) ** 2
    T = 2 * math.pi / omega
    n = int(round(T * fs))
    if n >= 2 and 2 * n <= x.size:
        e1, e2 = float(np.sum(x[:n])), float(np.sum(x[n:2 * n]))
        if e1 > 0 and e2 > 0:
            return max(math.log(e1 / e2) / (2 * T), 0.01 * omega)
    e = np.cumsum(x)
    if e[-1] <= 0:
        return 0.05 * omega
    t63 = (int(np.searchsorted(e, (1 - math.exp(-1)) * e[-1])) + 0.5) / fs
    return max(1.0 / (2 * t63), 0.01 * omega)


@dataclass
class _Candidate:
    name: str
    columns: np.ndarray  # N x dof, unwhitened
    dof: int
    theta: tuple[float, ...]  # nonlinear parameters it brings

    def extend(self, st: Structure, theta: np.ndarray, dropped) -> tuple[Structure, np.ndarray]:
        k = 2 * st.n_modes
        if self.name == "limit cycle":
            return replace(st, sustained=True), np.append(theta[:k], self.theta)
        if self.name.endswith("drift"):
            return replace(st, baseline_order=st.baseline_order + 1), theta
        new = np.concatenate([theta[:k], self.theta, theta[k:]])
        return replace(st, n_modes=st.n_modes + 1), new


DRIFT_NAMES = {1: "linear drift", 2: "quadratic drift"}


def _candidates(t, fit: StructuredFit, fs: float, region, max_modes: int, limit_cycle: bool,
                noise: float) -> list[_Candidate]:
    """The components that could be added to ``fit``, in order of preference: a limit cycle
    (a sustained oscillation at the residual's spectral peak inside the decay's peak region), the
    next drift order, a further damped mode (the residual's strongest)."""
    st = fit.structure
    out = []
    duration = t[-1]
    main = fit.mode(primary_mode(fit, duration, region))
    if limit_cycle and not st.sustained and main.zeta > 0:
        # at the residual's line, and at the mode's natural frequency (where a cycle of a lightly
        # damped mode hides: the score test picks the one that explains more)
        w = _residual_line(fit.residual, fs, lc_band(main, region, duration))
        for v in ([w] if w is not None else []) + [2 * math.pi * main.fn_hz]:
            out.append(_Candidate("limit cycle", np.column_stack([np.cos(v * t), np.sin(v * t)]), 2, (v,)))
    if st.baseline_order < MAX_BASELINE_ORDER:
        order = st.baseline_order + 1
        col = legendre_basis(t, order, fit.t_range)[:, order:]
        out.append(_Candidate(DRIFT_NAMES[order], col, 1, ()))
    if st.n_modes < max_modes:
        poles = [complex(-fit.theta[2 * i], fit.theta[2 * i + 1]) for i in range(st.n_modes)]
        if st.sustained:
            poles.append(complex(0.0, fit.theta[2 * st.n_modes]))
        for sigma, w in _distinct(_residual_modes(t, fit, fs, noise, main), poles):
            e = np.exp(-sigma * t)
            out.append(_Candidate("damped mode", np.column_stack([e * np.cos(w * t), e * np.sin(w * t)]), 2,
                                  (sigma, w)))
    return out


def _stray_cycle(t, y, fit: StructuredFit, duration: float, region) -> StructuredFit | None:
    """``fit`` itself, unless its limit cycle oscillates outside the main mode's band
    (``lc_band``: a limit cycle of the mode oscillates near its frequency): then the fit
    without it (None if that fails)."""
    st = fit.structure
    if not st.sustained:
        return fit
    band = lc_band(fit.mode(primary_mode(fit, duration, region)), region, duration)
    if band[0] <= fit.omega_lc()[0] / (2 * math.pi) <= band[1]:
        return fit
    return _try(t, y, fit.theta[:2 * st.n_modes], replace(st, sustained=False),
                fit.noise if not fit.noise.white else None, duration, region)


def _tail_line(y: np.ndarray, fs: float, region, noise: float) -> float | None:
    """Angular frequency of a sustained sinusoid in the record's second half: at its periodogram
    peak in the peak region (the half detrended; a drift is fitted with it in each quarter), with an amplitude of five standard errors (white noise ``noise``)
    or more in each of its two halves, the later at least 0.7 of the earlier (a mode that still
    decays there, a displacer's, is not a limit cycle); else None."""
    tail = y[y.size // 2:]
    if tail.size < 16:  # at least 8 samples a quarter for its 4 parameters
        return None
    tt = np.arange(tail.size) / fs
    tail = tail - np.polyval(np.polyfit(tt, tail, 1), tt)  # a drift leaks into the periodogram
    w = _residual_line(tail, fs, region)
    if w is None:
        return None
    amps = []
    for part in (tail[: tail.size // 2], tail[tail.size // 2:]):
        tp = np.arange(part.size) / fs
        C = np.column_stack([np.cos(w * tp), np.sin(w * tp), np.ones(part.size), tp])
        amps.append(float(np.hypot(*np.linalg.lstsq(C, part, rcond=None)[0][:2])))
    enough = 5 * noise * math.sqrt(2 / (tail.size // 2))
    return w if min(amps) > enough and amps[1] > 0.7 * amps[0] else None


def lc_band(main: ModeEstimate, region, duration: float) -> tuple[float, float]:
    """Where a limit cycle of the main mode may oscillate [Hz]: from its damped frequency less
    its half-power half-width sigma / 2 pi to its natural frequency plus that (at least two
    Fourier bins either side), inside the spectral peak region."""
    half = max(abs(main.sigma_per_s) / (2 * math.pi), 2.0 / duration)
    return max(region[0], main.fd_hz - half), min(region[1], main.fn_hz + half)


def _residual_line(residual: np.ndarray, fs: float, region) -> float | None:
    """Angular frequency of the residual's periodogram peak inside ``region`` (zero padded 4x)."""
    n = residual.size
    m = 4 * n
    P = np.abs(np.fft.rfft(residual - residual.mean(), m)) ** 2
    f = np.fft.rfftfreq(m, 1 / fs)
    sel = np.flatnonzero((f >= region[0]) & (f <= region[1]) & (f > 0))
    if sel.size == 0:
        return None
    return 2 * math.pi * float(f[sel[np.argmax(P[sel])]])


def _noise_model(fit: StructuredFit, J: np.ndarray, cands: list[_Candidate]) -> NoiseModel:
    """AR model of the fit's residual with the model's Jacobian ``J`` and the candidates'
    columns projected out (what a better fit of the model, a limit cycle, a drift or a mode the
    model does not hold yet would take is not coloured noise)."""
    C = np.concatenate([J] + [c.columns for c in cands], axis=1)
    q = np.linalg.qr(C)[0]
    r = fit.residual
    r = r - q @ (q.T @ r)
    nm = fit_ar(r, C.shape[1])
    # An AR model from a short record (tens of samples a few periods long) is often noise
    # fitted to noise; one that puts less noise at the decay's frequency than white noise of
    # its variance would claim a precision the record does not hold: white noise then.
    if not nm.white:
        duration = fit.t_range[1] - fit.t_range[0]
        w = fit.mode(primary_mode(fit, duration)).fd_hz * 2 * math.pi * duration / max(r.size - 1, 1)
        if nm.relative_psd(w) < 1.0:
            return fit_ar(r, C.shape[1], max_order=0)
    return nm


def _same_noise(a: NoiseModel, b: NoiseModel, n: int) -> bool:
    if a.order != b.order:
        return False
    return a.white or float(np.max(np.abs(np.subtract(a.coefficients, b.coefficients)))) < 2 / math.sqrt(n)


class _GaussNewton:
    """One Gauss-Newton step of ``fit`` under noise model ``nm``: the whitened Jacobian (QR),
    the whitened residual orthogonal to it, its variance, the stepped parameters and their
    covariance, for the Wald and score tests."""

    def __init__(self, fit: StructuredFit, J: np.ndarray, nm: NoiseModel):
        if fit.whitened_jacobian is not None and nm.coefficients == fit.noise.coefficients:
            Jw, ew = fit.whitened_jacobian, fit.whitened_residual
        else:
            Jw = whiten(J, nm)
            ew = whiten(fit.residual, nm)
        self.q, r = np.linalg.qr(Jw)
        qe = self.q.T @ ew
        self.e = ew - self.q @ qe
        n, p = Jw.shape
        self.s2 = float(self.e @ self.e) / max(n - p, 1)
        try:
            rinv = np.linalg.inv(r)
        except np.linalg.LinAlgError:
            rinv = np.linalg.pinv(r)
        self.params = np.concatenate([fit.beta, fit.theta]) + rinv @ qe
        self.cov = self.s2 * (rinv @ rinv.T)

    def wald(self, idx) -> float:
        idx = np.atleast_1d(idx)
        v = self.params[idx]
        return _inverse_form(self.cov[np.ix_(idx, idx)], v)

    def score(self, Cw: np.ndarray) -> float:
        Cp = Cw - self.q @ (self.q.T @ Cw)
        g = Cp.T @ self.e
        return _inverse_form(Cp.T @ Cp, g) / self.s2


def _inverse_form(C: np.ndarray, v: np.ndarray) -> float:
    """v^T C^-1 v, 0 where C is singular. The tests have one or two degrees of freedom: their
    1 x 1 and 2 x 2 inverses written out (numpy's solve takes longer to call than to compute them)."""
    if v.size == 1:
        c, x = float(C[0, 0]), float(v[0])
        return x * (x / c) if c != 0 else 0.0
    if v.size == 2:
        (a, b), (c, d) = C.tolist()
        det = a * d - b * c
        if det == 0:
            return 0.0
        x, y = v.tolist()
        return (d * x * x - (b + c) * x * y + a * y * y) / det
    try:
        return float(v @ np.linalg.solve(C, v))
    except np.linalg.LinAlgError:
        return 0.0


def _optional_components(fit: StructuredFit, region) -> list[tuple[str, list[int], int, int]]:
    """(name, indices into [beta, theta], dof, mode number) of every component a model may
    drop: the drift's top order, the limit cycle's amplitude, each further damped mode's
    amplitude."""
    st = fit.structure
    out = []
    if st.baseline_order > 0:
        out.append((DRIFT_NAMES.get(st.baseline_order, "drift"), [st.baseline_order], 1, -1))
    nb = st.baseline_order + 1
    if st.sustained:
        j = nb + 2 * st.n_modes
        out.append(("limit cycle", [j, j + 1], 2, -1))
    main = primary_mode(fit, fit.t_range[1] - fit.t_range[0], region)
    for i in range(st.n_modes):
        if i != main:
            out.append(("damped mode", [nb + 2 * i, nb + 2 * i + 1], 2, i))
    return out


def _without(st: Structure, theta: np.ndarray, name: str, which: int) -> tuple[Structure, np.ndarray]:
    k = 2 * st.n_modes
    if name == "limit cycle":
        return replace(st, sustained=False), theta[:k]
    if name == "damped mode":
        return replace(st, n_modes=st.n_modes - 1), np.delete(theta, [2 * which, 2 * which + 1])
    return replace(st, baseline_order=st.baseline_order - 1), theta


def _distinct(cands: list[tuple[float, float]], poles: list[complex]) -> list[tuple[float, float]]:
    """Starting (sigma, omega) pairs whose poles -sigma + i omega lie more than 5 % of their
    magnitude from ``poles`` (a heavily damped decay and a limit cycle at nearly its frequency
    are distinct: their decay rates differ)."""
    out: list[tuple[float, float]] = []
    for sig, w in cands:
        z = complex(-sig, w)
        taken = list(poles)
        if w > 0 and all(abs(z - p) >= 0.05 * abs(z) for p in taken):
            out.append((sig, w))
    return out


def _try(t, y, theta0, st: Structure, noise, duration, region=None, iterate: bool = True,
         max_steps: int | None = None) -> StructuredFit | None:
    """A fit whose main mode oscillates (``_oscillates``), or None."""
    try:
        fit = fit_structure(t, y, theta0, st, noise, iterate=iterate, max_steps=max_steps)
    except (NotIdentifiable, np.linalg.LinAlgError, ValueError):
        return None
    within = SUSTAINED_FD_SPREAD if st.sustained else FD_SPREAD
    return fit if _oscillates(fit.mode(primary_mode(fit, duration, region)), duration, within) else None


def _oscillates(m: ModeEstimate, duration: float, within: float = FD_SPREAD) -> bool:
    """A mode the record determines as an oscillation: zeta below 0.9, at least one damped cycle
    in the record, and a damped frequency known to ``within`` of itself (FD_SPREAD; a fit's main
    mode beside a limit cycle SUSTAINED_FD_SPREAD)."""
    return -0.9 < m.zeta < 0.9 and m.fd_hz * duration >= 1 and m.fd_stderr_hz < within * m.fd_hz


def primary_mode(fit: StructuredFit, duration: float, region=None, by: str = "amplitude") -> int:
    """The main mode: of the oscillating damped modes (inside the spectral peak region widened
    by the mode's half-power bandwidth, if any is: ``_in_region``), the one with the largest amplitude at the release (``by="amplitude"``: what the
    model selection builds on) or the one that carries the most of the signal's energy over
    the record, A^2 (1 - e^(-2 sigma T)) / (2 sigma) (``by="energy"``: the mode that is
    reported, see ``reported_mode``). Other components may be anything that improves the fit
    (an overdamped displacer is a pair of real exponentials, the zeta -> 1 limit of the model);
    they are nuisance terms."""
    n = fit.structure.n_modes
    if n == 1:
        return 0
    memo = fit.__dict__.setdefault("_primary", {})  # a fit is frozen: its main mode is computed once
    key = (duration, region, by)
    if key not in memo:
        memo[key] = _primary(fit, n, duration, region, by)
    return memo[key]


def reported_mode(fit: StructuredFit, duration: float, region=None) -> int:
    """The mode a decay reports: the one that rings longest with the most energy, not a heavily
    damped one that is larger only at the release (a pluck's transient through the displacer's
    coupling, as in a sweep of config2)."""
    return primary_mode(fit, duration, region, by="energy")


def _primary(fit: StructuredFit, n: int, duration: float, region, by: str) -> int:
    modes = [fit.mode(i) for i in range(n)]
    within = SUSTAINED_FD_SPREAD if fit.structure.sustained else FD_SPREAD  # as ``_try`` judges it
    return _main_index(modes, [fit.amplitude(i)[0] for i in range(n)], [m.sigma_per_s for m in modes],
                       duration, region, by, within)


def _main_index(modes, amplitudes, sigmas, duration: float, region, by: str, within: float = FD_SPREAD) -> int:
    """Index of the main one of ``modes`` (ModeEstimates with their ``amplitudes`` at t = 0 and
    decay rates ``sigmas``): of the oscillating modes (``_oscillates`` with ``within``), inside
    the spectral peak ``region`` if any is, the largest amplitude (``by="amplitude"``) or energy
    over ``duration``; 0 if none oscillates."""
    ok = [_oscillates(m, duration, within) for m in modes]
    # as ``_choose`` judges a mode: in the region widened by its own bandwidth
    inside = [o and (region is None or _in_region(m, region, widened=True)) for m, o in zip(modes, ok)]
    pool = inside if any(inside) else ok
    if by == "energy":
        score = [_energy(a, s, duration) if p else -1.0 for a, s, p in zip(amplitudes, sigmas, pool)]
    else:
        score = [a if p else -1.0 for a, p in zip(amplitudes, pool)]
    return int(np.argmax(score))


def _energy(amplitude: float, sigma: float, duration: float) -> float:
    """Integral of (A e^(-sigma t))^2 over [0, duration]; -1 for an amplitude that is not a number."""
    if not math.isfinite(amplitude) or not math.isfinite(sigma):
        return -1.0
    x = 2 * sigma * duration
    factor = duration if abs(x) < 1e-9 else -math.expm1(-x) / (2 * sigma) if x > -700 else math.inf
    return amplitude**2 * factor


def _others(fit: StructuredFit, t: np.ndarray, region=None, i: int | None = None) -> np.ndarray:
    """The fitted model without its main mode (or mode ``i``) and its offset: drift, other modes, limit cycle."""
    st = fit.structure
    i = primary_mode(fit, t[-1], region) if i is None else i
    beta = fit.beta.copy()
    j = st.baseline_order + 1 + 2 * i
    beta[j:j + 2] = 0.0
    beta[0] = 0.0
    return fit.terms(t).basis() @ beta


def _residual_modes(t, fit: StructuredFit, fs: float, noise: float, main: ModeEstimate) -> list[tuple[float, float]]:
    """Starts for one more mode from what the fit leaves: the residual's spectral peak between
    one cycle in the record and fs / 8, with a third, one and three times the main mode's decay rate scaled to that
    frequency (at least one over the record's length); the score test picks among them."""
    try:
        w = 2 * math.pi * spectral_peak(fit.residual, fs, noise, min_hz=1.0 / max(t[-1], 1e-12), max_hz=fs / 8,
                                        stderr=False).freq_hz
    except NotIdentifiable:
        return []
    sigma = max(abs(main.zeta) * w, 1.0 / max(t[-1], 1e-12))
    return [(f * sigma, w) for f in (1 / 3, 1.0, 3.0)]


def _main_first(modes: tuple, duration: float, region) -> tuple:
    """The pencil's modes with its main one first, chosen as ``reported_mode`` chooses: of the
    oscillating modes (in the spectral peak region, if any is) the one with the most energy over
    the record (a growing pole counted as sustained), not the largest at the release."""
    if len(modes) < 2:
        return modes
    i = _main_index([m.mode for m in modes], [m.amplitude for m in modes],
                    [max(m.mode.sigma_per_s, 0.0) for m in modes], duration, region, "energy")
    return (modes[i],) + modes[:i] + modes[i + 1:]


def _pencil(y, fs, model_noise: NoiseModel, noise: float, fd_hint: float, max_modes: int,
            fit: StructuredFit | None, t: np.ndarray, region=None) -> Pencil:
    """The matrix pencil of the record (prewhitened when the noise is coloured: an AR filter
    maps every exponential onto itself, times a constant, and the noise onto white innovations,
    so the poles are those of the record), its main mode's error the Cramer-Rao bound at its
    estimate under the fitted model (drift, limit cycle, noise model) when there is one."""
    if model_noise.white:
        p = matrix_pencil(y, fs, noise if fit is None else model_noise.std, fd_hint, max_modes=max_modes)
    else:
        p = matrix_pencil(whiten(y, model_noise)[model_noise.order:], fs, model_noise.innovation_std, fd_hint,
                          max_modes=max_modes)
    p = replace(p, modes=_main_first(p.modes, t[-1] if t.size else 0.0, region))
    if fit is None:
        return p
    st = fit.structure
    m = p.modes[0]
    main = DampedSinusoid(m.amplitude, m.phase_rad, m.mode.sigma_per_s, 2 * math.pi * m.mode.fd_hz)
    lc = None
    if st.sustained:
        amp, _, phase = fit.amplitude(st.n_modes)
        lc = DampedSinusoid(amp, phase, 0.0, fit.omega_lc()[0])
    try:
        bound = cramer_rao_bound(t, p.offset, [main], model_noise.std, baseline_order=st.baseline_order,
                                 sustained=lc, noise=model_noise)[0]
    except (np.linalg.LinAlgError, ValueError):
        return p
    return replace(p, modes=(PencilMode(bound, m.amplitude, m.phase_rad),) + p.modes[1:])


# --------------------------------------------------------------------------- the choice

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
    frequency lies in the spectrum's peak region (widened by the mode's half-power bandwidth),
    with a full cycle of it in the record."""
    why_not, warns = [], []
    lo, hi = a.peak_region_hz
    duration = a.n_samples / a.sample_rate_hz
    if a.fit is not None and (below := _below_noise(a, duration)):
        raise NotIdentifiable(below)  # the best-fitting mode is noise: no method has a decay to measure
    if a.fit is None and a.pencil is None:  # nor is there one where the biased methods would look
        raise NotIdentifiable("no mode above the noise: least squares " + a.errors.get("least_squares", "failed")
                              + "; matrix_pencil " + a.errors.get("matrix_pencil", "failed"))
    for name in ("least_squares", "matrix_pencil", "hilbert", "log_decrement", "half_power"):
        m = a.mode(name)
        if m is None:
            why_not.append(f"{name} did not run ({a.errors.get(name, 'no result')})")
            continue
        if not (math.isfinite(m.zeta_stderr) and 0 < m.zeta < 0.9):
            why_not.append(f"{name} gave no damping ratio (zeta {m.zeta:.3g})")
            continue
        if not _in_region(m, (lo, hi), widened=True):
            why_not.append(f"{name}'s f_d {m.fd_hz:.4g} Hz lies outside the spectral peak ({lo:.4g}-{hi:.4g} Hz)")
            continue
        if m.fd_hz * duration < 1:
            why_not.append(f"{name}'s f_d {m.fd_hz:.4g} Hz makes less than one cycle in the record ({duration:.3g} s)")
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
            if name not in HONEST and (o.zeta_stderr > chosen.zeta_stderr or o.fn_stderr_hz > chosen.fn_stderr_hz):
                # a method whose error leaves out its bias, chosen because the honest ones gave
                # no damping ratio: it knows no more than they do
                chosen = replace(chosen, zeta_stderr=max(chosen.zeta_stderr, o.zeta_stderr),
                                 fn_stderr_hz=max(chosen.fn_stderr_hz, o.fn_stderr_hz),
                                 fd_stderr_hz=max(chosen.fd_stderr_hz, o.fd_stderr_hz))
                warns.append(f"{name}'s errors widened to those of {other}, which gave no damping ratio")
            widened, note = _cross_check(chosen, o, name, other)
            if note:
                warns.append(note)
                chosen = widened
        return name, what, chosen, warns
    raise NotIdentifiable("no method gave a damping ratio: " + "; ".join(why_not))


def _below_noise(a: DecayAnalysis, duration: float) -> str:
    """Why least squares' mode is not a decay above the noise ("" if it is): its amplitude at
    the record's start below BELOW_NOISE noise std, or the Wald statistic of its amplitude (its
    two linear coefficients, the model's other parameters known: a nuisance component nearly
    degenerate with the decay widens its error, not its presence) below the threshold of a mode
    searched for over the peak region (TEST_ALPHA over the independent frequencies there)."""
    fit, i = a.fit, a.primary
    Jw = fit.whitened_jacobian
    if Jw is None:
        return ""
    j = fit.structure.baseline_order + 1 + 2 * i
    b, Jj = fit.beta[j:j + 2], Jw[:, j:j + 2]
    s2 = fit.whitened_rss / max(1, fit.n_samples - fit.structure.n_params)
    stat = float(b @ (Jj.T @ Jj) @ b) / s2
    threshold = chi2_isf(TEST_ALPHA / max(1.0, duration * (a.peak_region_hz[1] - a.peak_region_hz[0])), 2)
    amplitude, noise = fit.amplitude(i)[0], float(np.std(fit.residual))
    if stat >= threshold and amplitude >= BELOW_NOISE * noise:
        return ""
    return (f"no decay above the noise: least squares' best mode starts at {amplitude:.3g} ({amplitude / noise:.2g} "
            f"noise std) with an amplitude Wald statistic of {stat:.3g} (threshold {threshold:.3g})")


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
