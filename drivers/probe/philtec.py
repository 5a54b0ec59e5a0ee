"""Philtec reflectance (D-series) fiber-optic displacement probe: calibration and reader.

A Philtec D-series probe's analog output depends on the tip-to-target gap: it rises steeply
on the *near side* from ~0 V at contact to an optical peak, then falls slowly on the *far
side* (Philtec D12 data sheet: "dual functions far side / near side", 40 mV/um near-side and
5 mV/um far-side sensitivity, 2 mm total range; each probe ships with a calibration chart of
output voltage against gap, to be used "as a lookup table using the XY calibration data
points"). The gain is set in situ so that the peak reads full scale.

`PhiltecCalibration` holds such a chart. The voltage as a function of gap is the monotone
piecewise-cubic Hermite interpolant (PCHIP, Fritsch & Carlson 1980; scipy
``PchipInterpolator``) of the whole table: it passes through every point, never overshoots
between points and has zero slope at the peak. The gap is recovered from a voltage on one
branch only, the ``side`` the probe is operated on, by inverting that same interpolant
exactly (bisection inside the bracketing interval, where it is monotone), so
``gap_from_volts(volts_from_gap(g)) == g`` to rounding on the chosen side.
Outside the calibrated range the answer is NaN: nothing is extrapolated, and the reader
counts such samples (`PhiltecProbe.out_of_range_count`), and those on the ADC's rails
(`PhiltecProbe.rail_count`), so a run can say how many it lost.

Philtec's set-up procedure normalises the gain so that the optical peak reads the sheet's
peak voltage; where the peak measured in situ differs, `PhiltecCalibration.rescaled` scales
the sheet's voltages by measured/sheet peak (the chart's shape in gap is the probe's
optics, its scale the gain). A sheet can be read from a CSV file (`PhiltecCalibration.from_csv`).
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
from scipy.interpolate import PchipInterpolator

from drivers.daq.base import AnalogInput
from drivers.errors import ConfigError

SIDES = ("near", "far")
_BISECTIONS = 60  # halves the bracketing interval below double precision
#: a standoff where the chart's slope is below this fraction of the side's steepest slope is
#: refused: near the optical peak the output hardly changes with gap (no sensitivity)
MIN_SLOPE_FRACTION = 0.1
_GAP_UNITS = {"gap_m": 1.0, "gap_mm": 1e-3, "gap_um": 1e-6, "gap_mil": 25.4e-6}
_HEADER = re.compile(r"^\s*(?P<name>[a-z]+)\s*(?:[\[(_]\s*(?P<unit>[^\])]*?)\s*[\])]?)?\s*$")


def _column_name(cell: str) -> str:
    """A header cell as a column key: ``gap_mm``, ``gap [mm]``, ``Gap (mm)`` -> ``gap_mm``;
    ``volts``, ``volts [V]``, ``Volts (V)`` -> ``volts``."""
    m = _HEADER.match(cell.strip().lower().replace("µm", "um"))
    if not m:
        return cell.strip().lower()
    name, unit = m.group("name"), (m.group("unit") or "").strip()
    if name == "gap":
        return f"gap_{unit}" if unit else "gap"
    return name if name == "volts" and unit in ("", "v") else f"{name}_{unit}" if unit else name


class PhiltecCalibration:
    """A probe calibration chart: ``volts[i]`` is the output at gap ``gap_m[i]``.

    Parameters
    ----------
    gap_m: gaps in metres, strictly increasing.
    volts: output voltages at those gaps.
    side: ``"near"`` (the rising branch, up to the peak) or ``"far"`` (the falling branch,
        from the peak on); the chosen branch must be strictly monotonic and have at least
        4 points. A chart may list one branch only.
    """

    def __init__(self, gap_m, volts, side: str) -> None:
        gap = np.array(gap_m, dtype=np.float64)
        v = np.array(volts, dtype=np.float64)
        if side not in SIDES:
            raise ConfigError(f"side must be 'near' or 'far', got {side!r}")
        if gap.ndim != 1 or v.shape != gap.shape:
            raise ConfigError(
                f"gap_m and volts must be 1-D of equal length, got shapes {gap.shape} and {v.shape}"
            )
        if gap.size < 4:
            raise ConfigError(f"a calibration needs at least 4 points, got {gap.size}")
        for name, arr in (("gap_m", gap), ("volts", v)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                value = float(arr[bad[0]])
                raise ConfigError(f"{name}[{bad[0]}] = {value!r} is not a finite number")
        steps = np.flatnonzero(np.diff(gap) <= 0)
        if steps.size:
            i = steps[0] + 1
            raise ConfigError(
                f"gap_m must increase strictly: gap_m[{i}] = {float(gap[i])!r} m "
                f"follows gap_m[{i - 1}] = {float(gap[i - 1])!r} m"
            )
        peak = int(np.argmax(v))
        lo, hi = (0, peak) if side == "near" else (peak, gap.size - 1)
        if hi - lo + 1 < 4:
            raise ConfigError(
                f"the {side} side (peak {float(v[peak])!r} V at gap {float(gap[peak])!r} m) "
                f"has only {hi - lo + 1} calibration points; at least 4 are needed"
            )
        sign = 1.0 if side == "near" else -1.0
        wrong = np.flatnonzero(sign * np.diff(v[lo : hi + 1]) <= 0)
        if wrong.size:
            i = lo + wrong[0] + 1
            trend = "rise" if side == "near" else "fall"
            raise ConfigError(
                f"the {side} side must {trend} strictly: volts[{i}] = {float(v[i])!r} V at gap "
                f"{float(gap[i])!r} m does not {trend} from volts[{i - 1}] = {float(v[i - 1])!r} V"
            )
        gap.flags.writeable = False
        v.flags.writeable = False
        self.gap_m, self.volts, self.side = gap, v, side
        self._curve = PchipInterpolator(gap, v, extrapolate=False)
        self._lo, self._hi, self._sign = lo, hi, sign
        self.peak_gap_m, self.peak_v = float(gap[peak]), float(v[peak])
        self.gap_range_m = (float(gap[lo]), float(gap[hi]))
        self.volts_range = (float(v[lo:hi + 1].min()), float(v[lo:hi + 1].max()))

    @classmethod
    def default_d_series(cls, side: str = "far", peak_v: float = 5.0) -> PhiltecCalibration:
        """A realistic D-series-like chart, for simulation when no probe sheet is at hand.

        ASSUMPTION (no real sheet was available): the shape
        V(g) = peak_v * (a + b) x**a / (b + a x**(a + b)), x = g / g_peak, with a = 2,
        b = 0.65, g_peak = 0.23 mm, peak at full scale ``peak_v`` (5 V assumed) is tuned to
        the Philtec D12 data-sheet figures: about 40 mV/um steepest near-side slope, about
        5 mV/um steepest far-side slope, 2 mm total range. It is tabulated like a chart:
        every 10 um to 0.30 mm, then every 50 um to 2.00 mm.
        """
        a, b, g_peak = 2.0, 0.65, 0.23e-3
        gap = np.concatenate([np.arange(0, 30) * 10e-6, 0.30e-3 + np.arange(0, 35) * 50e-6])
        x = gap / g_peak
        volts = peak_v * (a + b) * x**a / (b + a * x ** (a + b))
        return cls(gap, volts, side)

    @classmethod
    def from_csv(cls, path, side: str | None = None) -> PhiltecCalibration:
        """Read a calibration sheet from a CSV file.

        The first non-comment row is the header: a gap column named with its unit
        (``gap_m``, ``gap_mm``, ``gap_um``, ``gap_mil``, or ``gap [mm]`` / ``Gap (mm)``) and a
        ``volts`` column (``volts [V]``), in either order; further columns are ignored; lines
        starting with ``#`` and blank lines are skipped. A row ``side,near`` or ``side,far``
        may name the branch.

        Parameters
        ----------
        path : str or Path
            The CSV file.
        side : {"near", "far"}, optional
            The branch the probe is operated on. Default: the sheet's ``side`` row, else the
            side on which the whole table is monotonic (near: rising, far: falling).

        Returns
        -------
        PhiltecCalibration

        Raises
        ------
        ConfigError
            One line naming the file and the row (1-based line number) of any problem:
            unreadable file, missing columns, a value that is not a finite number, too few
            points, or a chart that is not monotonic on the chosen side.

        Examples
        --------
        >>> import tempfile, os
        >>> f = tempfile.NamedTemporaryFile("w", suffix=".csv", delete=False)
        >>> _ = f.write("gap_mm,volts\\n0.5,4.0\\n1.0,3.0\\n1.5,2.0\\n2.0,1.0\\n"); f.close()
        >>> PhiltecCalibration.from_csv(f.name, "far").gap_range_m
        (0.0005, 0.002)
        >>> os.unlink(f.name)
        """
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8-sig")
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{path}: cannot read the calibration sheet: {exc}") from None
        rows = [(i, row) for i, row in enumerate(csv.reader(text.splitlines()), start=1)
                if row and any(cell.strip() for cell in row) and not row[0].lstrip().startswith("#")]
        if not rows:
            raise ConfigError(f"{path}: the calibration sheet is empty")
        sheet_side = [row[1].strip().lower() for _, row in rows if row[0].strip().lower() == "side" and len(row) > 1]
        rows = [(i, row) for i, row in rows if row[0].strip().lower() != "side"]
        if not rows:
            raise ConfigError(f"{path}: the calibration sheet has no table")
        line, header = rows[0]
        names = [_column_name(cell) for cell in header]
        gap_col = next((k for k, name in enumerate(names) if name in _GAP_UNITS), None)
        if gap_col is None or "volts" not in names:
            raise ConfigError(f"{path}: row {line}: the header must name a gap column "
                              f"({', '.join(_GAP_UNITS)}) and a volts column, got {header!r}")
        volt_col, scale = names.index("volts"), _GAP_UNITS[names[gap_col]]
        gap, volts, lines = [], [], [line for line, _ in rows[1:]]
        for line, row in rows[1:]:
            try:
                g, v = float(row[gap_col]), float(row[volt_col])
            except (IndexError, ValueError):
                raise ConfigError(f"{path}: row {line}: expected numbers in columns {names[gap_col]!r} and "
                                  f"'volts', got {row!r}") from None
            if not (np.isfinite(g) and np.isfinite(v)):
                raise ConfigError(f"{path}: row {line}: {row!r} is not finite")
            gap.append(g * scale)
            volts.append(v)
        if side is None:
            d = np.diff(volts)
            side = (sheet_side[0] if sheet_side else "near" if d.size and (d > 0).all()
                    else "far" if d.size and (d < 0).all() else None)
            if side is None:
                raise ConfigError(f"{path}: the sheet covers both sides of the probe's peak; add a row "
                                  f"'side,near' or 'side,far' for the side the probe works on")
        try:
            return cls(gap, volts, side)
        except ConfigError as exc:
            index = re.search(r"\[(\d+)\]", str(exc))  # the table index the check names -> the file's row
            where = f"row {lines[int(index.group(1))]}: " if index and int(index.group(1)) < len(lines) else ""
            raise ConfigError(f"{path}: {where}{exc}") from None

    def rescaled(self, peak_v: float) -> PhiltecCalibration:
        """The same chart with its voltages scaled so that the optical peak reads ``peak_v``.

        Raises
        ------
        ConfigError
            ``peak_v`` not finite and > 0.
        """
        if not (np.isfinite(peak_v) and peak_v > 0):
            raise ConfigError(f"peak_v must be a finite voltage > 0, got {peak_v!r}")
        return PhiltecCalibration(self.gap_m, self.volts * (peak_v / self.peak_v), self.side)

    def slope_v_per_m(self, gap_m):
        """The chart's slope dV/dgap at ``gap_m``, V/m (the PCHIP's derivative)."""
        g = np.asarray(gap_m, dtype=np.float64)
        return _like(self._curve.derivative()(g), g)

    def volts_from_gap(self, gap_m):
        """Output voltage at ``gap_m`` (whole chart, both sides); NaN outside the chart."""
        g = np.asarray(gap_m, dtype=np.float64)
        return _like(self._curve(g), g)

    def gap_from_volts(self, volts):
        """Gap in metres on the chosen side; NaN for voltages outside that side's range."""
        v = np.asarray(volts, dtype=np.float64)
        flat = v.reshape(-1)
        out = np.full(flat.shape, np.nan)
        inside = (flat >= self.volts_range[0]) & (flat <= self.volts_range[1])
        if inside.any():
            out[inside] = self._invert(flat[inside])
        return _like(out.reshape(v.shape), v)

    def _invert(self, v: np.ndarray) -> np.ndarray:
        lo, hi, sign = self._lo, self._hi, self._sign
        nodes = sign * self.volts[lo : hi + 1]  # increasing on either side
        interval = lo + np.clip(np.searchsorted(nodes, sign * v, side="right") - 1, 0, hi - lo - 1)
        c = self._curve.c[:, interval]
        left = np.zeros_like(v)
        right = np.diff(self.gap_m)[interval].copy()
        for _ in range(_BISECTIONS):
            mid = 0.5 * (left + right)
            below = sign * (((c[0] * mid + c[1]) * mid + c[2]) * mid + c[3] - v) < 0
            left = np.where(below, mid, left)
            right = np.where(below, right, mid)
        return self.gap_m[interval] + 0.5 * (left + right)

    def __repr__(self) -> str:
        return (
            f"PhiltecCalibration({self.gap_m.size} points, side={self.side!r}, "
            f"peak {self.peak_v:.4g} V at {self.peak_gap_m * 1e3:.4g} mm)"
        )


class PhiltecProbe:
    """A Philtec probe read through an analog input.

    The target's displacement from rest is ``direction * (standoff_m - gap)``: with
    ``direction=+1`` a target moving towards the probe tip (gap shrinking) is a positive
    displacement. ``standoff_m`` is the rest gap and must lie on the calibration's side, where
    the chart's slope is at least ``min_slope_fraction`` of the side's steepest (not at the
    optical peak). ``out_of_range_count`` and ``rail_count`` count, since construction, the
    samples that fell outside the chart (NaN displacement) and those on the ADC's rails
    (within two codes of the input range's ends, for inputs that say their ``range_v``).
    """

    def __init__(
        self,
        ai: AnalogInput,
        calibration: PhiltecCalibration,
        standoff_m: float,
        direction: int = +1,
        min_slope_fraction: float = MIN_SLOPE_FRACTION,
    ) -> None:
        if direction not in (+1, -1):
            raise ConfigError(f"direction must be +1 or -1, got {direction!r}")
        lo, hi = calibration.gap_range_m
        if not lo <= standoff_m <= hi:
            raise ConfigError(
                f"standoff_m = {standoff_m!r} m is outside the {calibration.side} side of the "
                f"calibration ({lo!r} .. {hi!r} m)"
            )
        side = np.linspace(lo, hi, 2001)
        steepest = float(np.max(np.abs(calibration.slope_v_per_m(side))))
        slope = abs(float(calibration.slope_v_per_m(standoff_m)))
        if slope < min_slope_fraction * steepest:
            raise ConfigError(
                f"standoff_m = {standoff_m!r} m is too close to the optical peak ({calibration.peak_gap_m!r} m): "
                f"the chart's slope there is {slope * 1e-3:.3g} mV/um, under {min_slope_fraction:g} of the "
                f"{calibration.side} side's steepest {steepest * 1e-3:.3g} mV/um; move the probe"
            )
        self.ai, self.calibration = ai, calibration
        self.standoff_m, self.direction = float(standoff_m), int(direction)
        self.slope_v_per_m = slope
        range_v = getattr(ai, "range_v", None)
        lsb = getattr(ai, "lsb_v", None)
        if range_v is not None:
            tol = 2.0 * lsb if lsb else 1e-4 * (range_v[1] - range_v[0])
            self._rails: tuple[float, float] | None = (range_v[0] + tol, range_v[1] - tol)
        else:
            self._rails = None
        self.out_of_range_count = 0  # samples outside the chart's side (displacement NaN)
        self.rail_count = 0  # samples on the ADC's rails (clipped input)
        self.samples_read = 0

    @property
    def sample_rate_hz(self) -> float:
        return self.ai.sample_rate_hz

    @property
    def channel(self) -> str:
        return self.ai.channel

    def start(self) -> None:
        self.ai.start()

    def read(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The next ``n`` samples: (volts, displacement_m); NaN where off the calibration."""
        volts = self.ai.read(n)
        gap = self.calibration.gap_from_volts(volts)
        self.samples_read += volts.size
        self.out_of_range_count += int(np.count_nonzero(np.isnan(gap)))
        if self._rails is not None:
            self.rail_count += int(np.count_nonzero((volts <= self._rails[0]) | (volts >= self._rails[1])))
        return volts, self.direction * (self.standoff_m - gap)

    def close(self) -> None:
        self.ai.close()


def _like(values: np.ndarray, template: np.ndarray):
    """A float for a scalar input, an array otherwise."""
    return float(values) if template.ndim == 0 else values
