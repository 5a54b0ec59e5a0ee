"""Temperature sensors of a TEC controller: resistance <-> temperature, vectorised, both ways.

* Steinhart-Hart NTC thermistor (Steinhart & Hart 1968; the form TEC controllers store, e.g.
  Arroyo ``TEC:CONST A,B,C``, ILX LDT-5900 ``CONST:THERM C1,C2,C3``, scaled mantissas):
  ``1/T = a + b ln R + c (ln R)**3``, T in kelvin. The inverse is the closed-form root of
  that depressed cubic in ln R: with y = (a - 1/T)/c and s = sqrt((b/3c)**3 + y**2/4),
  ``ln R = cbrt(s - y/2) - cbrt(s + y/2)``; for c = 0 it is ``(1/T - a)/b``.
* Beta ("exponential method", Thorlabs TED4000 ``SENS:TEMP:THER:EXP:R0 / T0 / BETA``):
  ``R = r0 exp(beta (1/T - 1/T0))``; it is Steinhart-Hart with ``c = 0`` exactly
  (``a = 1/T0 - ln(r0)/beta``, ``b = 1/beta``): `BetaThermistor.steinhart_hart`.
* Platinum RTD, Callendar-Van Dusen (IEC 60751:2008):
  ``R = R0 (1 + A t + B t**2)`` for t >= 0 C and ``R = R0 (1 + A t + B t**2 + C (t - 100) t**3)``
  below, t in C; IEC 60751 coefficients A = 3.9083e-3 /C, B = -5.775e-7 /C**2,
  C = -4.183e-12 /C**4 (`PT100_IEC60751`). Arroyo TECSources take an RTD's constants as
  ``TEC:CONST A*1e3,B*1e6,C*1e12,R0`` (see drivers/tec/arroyo.py).

Fits from a resistance-temperature table of any length (`fit_steinhart_hart`, `fit_beta`)
are linear least squares in 1/T, each row weighted by T**2 so that what is minimised is
(to first order) the temperature error, and return the residuals in C.

Temperatures are in degrees Celsius at the interface, resistances in ohms. A scalar input
gives a float, an array an array of the same shape.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Union

import numpy as np

from drivers.errors import ConfigError

ZERO_C_K = 273.15


def _positive(name: str, x) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    bad = ~(np.isfinite(x) & (x > 0))
    if bad.any():
        raise ConfigError(f"{name} must be finite and > 0, got {float(x[bad].reshape(-1)[0])!r}")
    return x


def _kelvin(temperature_c) -> np.ndarray:
    t = np.asarray(temperature_c, dtype=np.float64)
    bad = ~(np.isfinite(t) & (t > -ZERO_C_K))
    if bad.any():
        value = float(t[bad].reshape(-1)[0])
        raise ConfigError(f"temperature must be finite and above -273.15 C, got {value!r} C")
    return t + ZERO_C_K


def _celsius(inv_t: np.ndarray, r: np.ndarray) -> np.ndarray:
    bad = ~(inv_t > 0)
    if bad.any():
        raise ConfigError(
            f"resistance {float(r[bad].reshape(-1)[0])!r} ohm lies outside the model (1/T <= 0)"
        )
    return 1.0 / inv_t - ZERO_C_K


def _like(values: np.ndarray, template: np.ndarray):
    return float(values) if template.ndim == 0 else values


@dataclass(frozen=True)
class SteinhartHart:
    """Steinhart-Hart coefficients a (1/K), b (1/K), c (1/K) for R in ohms.

    An NTC needs b > 0 and c >= 0 (then 1/T rises monotonically with ln R).

    Examples
    --------
    >>> sh = SteinhartHart(8.0965e-4, 2.11636e-4, 7.0742e-8)   # ATC Semitec 104GT-2
    >>> round(sh.temperature_c(sh.resistance_ohm(150.0)), 9)
    150.0
    """

    a: float
    b: float
    c: float

    def __post_init__(self) -> None:
        if not all(np.isfinite([self.a, self.b, self.c])):
            raise ConfigError(f"Steinhart-Hart coefficients must be finite, got {self}")
        if not self.b > 0 or not self.c >= 0:
            raise ConfigError(f"an NTC needs b > 0 and c >= 0, got b = {self.b!r}, c = {self.c!r}")

    def temperature_c(self, resistance_ohm):
        """Temperature (C) at a resistance (ohm)."""
        r = _positive("resistance_ohm", resistance_ohm)
        ln_r = np.log(r)
        return _like(_celsius(self.a + self.b * ln_r + self.c * ln_r**3, r), r)

    def resistance_ohm(self, temperature_c):
        """Resistance (ohm) at a temperature (C)."""
        t_k = _kelvin(temperature_c)
        if self.c == 0:
            ln_r = (1.0 / t_k - self.a) / self.b
        else:
            y = (self.a - 1.0 / t_k) / self.c
            s = np.sqrt((self.b / (3.0 * self.c)) ** 3 + y**2 / 4.0)
            ln_r = np.cbrt(s - y / 2.0) - np.cbrt(s + y / 2.0)
        return _like(np.exp(ln_r), t_k)

    @classmethod
    def fit(cls, temperatures_c, resistances_ohm) -> SteinhartHart:
        """The least-squares coefficients through a table (exact for 3 points).

        See `fit_steinhart_hart` for the residuals.
        """
        return fit_steinhart_hart(temperatures_c, resistances_ohm).model


@dataclass(frozen=True)
class BetaThermistor:
    """Beta model: ``r0_ohm`` at ``t0_c``, ``beta_k`` in kelvin (all > 0)."""

    r0_ohm: float
    t0_c: float
    beta_k: float

    def __post_init__(self) -> None:
        _positive("r0_ohm", self.r0_ohm)
        _positive("beta_k", self.beta_k)
        _kelvin(self.t0_c)

    def temperature_c(self, resistance_ohm):
        """Temperature (C) at a resistance (ohm)."""
        r = _positive("resistance_ohm", resistance_ohm)
        inv_t = 1.0 / (self.t0_c + ZERO_C_K) + np.log(r / self.r0_ohm) / self.beta_k
        return _like(_celsius(inv_t, r), r)

    def resistance_ohm(self, temperature_c):
        """Resistance (ohm) at a temperature (C)."""
        t_k = _kelvin(temperature_c)
        return _like(
            self.r0_ohm * np.exp(self.beta_k * (1.0 / t_k - 1.0 / (self.t0_c + ZERO_C_K))), t_k
        )

    def steinhart_hart(self) -> SteinhartHart:
        """The identical Steinhart-Hart form (c = 0), for controllers that store a, b, c."""
        return SteinhartHart(1.0 / (self.t0_c + ZERO_C_K) - np.log(self.r0_ohm) / self.beta_k,
                             1.0 / self.beta_k, 0.0)


@dataclass(frozen=True)
class PlatinumRTD:
    """Callendar-Van Dusen platinum RTD (IEC 60751): ``r0_ohm`` at 0 C, a (1/C), b (1/C**2),
    c (1/C**4, used below 0 C only).

    Examples
    --------
    >>> round(PT100_IEC60751.resistance_ohm(315.0), 3)
    217.381
    >>> round(PT100_IEC60751.temperature_c(18.52), 2)    # IEC 60751 table: 18.52 ohm at -200 C
    -200.0
    """

    r0_ohm: float = 100.0
    a: float = 3.9083e-3
    b: float = -5.775e-7
    c: float = -4.183e-12

    def __post_init__(self) -> None:
        _positive("r0_ohm", self.r0_ohm)
        if not all(np.isfinite([self.a, self.b, self.c])) or not self.a > 0:
            raise ConfigError(f"RTD coefficients must be finite with a > 0, got {self}")
        if self.b < 0 and self.a / (-2.0 * self.b) < 850.0:
            raise ConfigError(
                f"RTD coefficients a = {self.a!r}, b = {self.b!r} turn over below 850 C (not platinum)"
            )

    def resistance_ohm(self, temperature_c):
        """Resistance (ohm) at a temperature (C)."""
        t = _kelvin(temperature_c) - ZERO_C_K
        ratio = 1.0 + self.a * t + self.b * t**2 + np.where(t < 0, self.c * (t - 100.0) * t**3, 0.0)
        return _like(self.r0_ohm * ratio, t)

    def temperature_c(self, resistance_ohm):
        """Temperature (C) at a resistance (ohm): the quadratic's root, Newton below 0 C."""
        r = _positive("resistance_ohm", resistance_ohm)
        ratio = r / self.r0_ohm
        if self.b == 0:
            t = (ratio - 1.0) / self.a
        else:
            t = (-self.a + np.sqrt(self.a**2 - 4.0 * self.b * (1.0 - ratio))) / (2.0 * self.b)
        cold = t < 0
        if np.any(cold) and self.c != 0:
            tc = np.where(cold, t, 0.0)
            for _ in range(30):
                f = 1.0 + self.a * tc + self.b * tc**2 + self.c * (tc - 100.0) * tc**3 - ratio
                df = self.a + 2 * self.b * tc + self.c * (4 * tc**3 - 300.0 * tc**2)
                tc = tc - f / df
            t = np.where(cold, tc, t)
        return _like(t, r)


PT100_IEC60751 = PlatinumRTD()

Sensor = Union[SteinhartHart, BetaThermistor, PlatinumRTD]


@dataclass(frozen=True)
class ThermistorFit:
    """A model fitted to a resistance-temperature table, with its residuals.

    ``residuals_c[i]`` is ``model.temperature_c(r[i]) - t[i]`` in C; ``rms_c`` and
    ``max_abs_c`` summarise them.
    """

    model: SteinhartHart | BetaThermistor
    temperatures_c: np.ndarray
    resistances_ohm: np.ndarray
    residuals_c: np.ndarray

    @property
    def rms_c(self) -> float:
        return float(np.sqrt(np.mean(self.residuals_c**2)))

    @property
    def max_abs_c(self) -> float:
        return float(np.max(np.abs(self.residuals_c)))


def _table(temperatures_c, resistances_ohm, minimum: int) -> tuple[np.ndarray, np.ndarray]:
    t_k = _kelvin(temperatures_c)
    r = _positive("resistances_ohm", resistances_ohm)
    if t_k.ndim != 1 or r.shape != t_k.shape:
        raise ConfigError(f"a table needs 1-D temperatures and resistances of equal length, "
                          f"got shapes {t_k.shape} and {r.shape}")
    if t_k.size < minimum:
        raise ConfigError(f"the fit needs at least {minimum} points, got {t_k.size}")
    if np.unique(r).size < minimum:
        raise ConfigError(f"the fit needs at least {minimum} distinct resistances, got {r.tolist()}")
    order = np.argsort(t_k)
    if np.any(np.diff(r[order]) >= 0):
        i = int(order[int(np.flatnonzero(np.diff(r[order]) >= 0)[0]) + 1])
        raise ConfigError(f"an NTC's resistance must fall as temperature rises: row {i} "
                          f"({float(t_k[i] - ZERO_C_K)!r} C, {float(r[i])!r} ohm) breaks the order")
    return t_k, r


def _weighted_lstsq(columns: list[np.ndarray], t_k: np.ndarray) -> np.ndarray:
    w = t_k**2  # d(T) = -T**2 d(1/T): weighting by T**2 minimises temperature error
    matrix = np.column_stack(columns) * w[:, None]
    coef, *_ = np.linalg.lstsq(matrix, w / t_k, rcond=None)
    return coef


def _result(model, t_k: np.ndarray, r: np.ndarray) -> ThermistorFit:
    t_c = t_k - ZERO_C_K
    return ThermistorFit(model, t_c, r, model.temperature_c(r) - t_c)


def fit_steinhart_hart(temperatures_c, resistances_ohm) -> ThermistorFit:
    """Least-squares Steinhart-Hart coefficients from a table of >= 3 points.

    Parameters
    ----------
    temperatures_c, resistances_ohm : array_like
        The table (any order, any length >= 3, distinct resistances falling with temperature).

    Returns
    -------
    ThermistorFit
        ``model`` (a `SteinhartHart`) and ``residuals_c``.

    Raises
    ------
    ConfigError
        Too few points, a non-finite value, or a table that is not an NTC's.

    Examples
    --------
    >>> fit = fit_steinhart_hart([20.0, 150.0, 300.0], [126800.0, 1360.0, 80.65])
    >>> round(fit.max_abs_c, 9), round(fit.model.temperature_c(1360.0), 6)
    (0.0, 150.0)
    """
    t_k, r = _table(temperatures_c, resistances_ohm, 3)
    ln_r = np.log(r)
    a, b, c = _weighted_lstsq([np.ones_like(ln_r), ln_r, ln_r**3], t_k)
    return _result(SteinhartHart(float(a), float(b), float(max(c, 0.0))), t_k, r)


def fit_beta(temperatures_c, resistances_ohm, t0_c: float = 25.0) -> ThermistorFit:
    """Least-squares Beta model (``r0_ohm`` at ``t0_c``) from a table of >= 2 points.

    Parameters
    ----------
    temperatures_c, resistances_ohm : array_like
        The table.
    t0_c : float
        Reference temperature of the model, C.

    Returns
    -------
    ThermistorFit
        ``model`` (a `BetaThermistor`) and ``residuals_c``.

    Raises
    ------
    ConfigError
        Too few points, a non-finite value, or a table that is not an NTC's.
    """
    t_k, r = _table(temperatures_c, resistances_ohm, 2)
    ln_r = np.log(r)
    a, b = _weighted_lstsq([np.ones_like(ln_r), ln_r], t_k)
    beta = 1.0 / b
    r0 = float(np.exp(beta * (1.0 / (t0_c + ZERO_C_K) - a)))  # a = 1/T0 - ln(r0)/beta
    return _result(BetaThermistor(r0, t0_c, float(beta)), t_k, r)
