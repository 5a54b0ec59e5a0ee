"""``lab.tec``: the hot end's temperature controller during a run, as calls that are validated, read back and logged."""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..setupfile import RAMP_RATE_MARGIN
from .loop import RunFailed
from .safety import heater_off
from .tasks import Ramp, Stable

if TYPE_CHECKING:
    from drivers.tec.controller import TECState

    from .session import Session

#: ``set`` to a setpoint more than this above the hot end, with a rise limit in the setup, heats
#: along a ramp at half that limit instead of at full power (which would trip the guard).
SET_RAMP_ABOVE_C = 5.0


class TEC:
    """The hot end's temperature controller during a run (``lab.tec``).

    Every setpoint goes through the driver, which validates it against the setup's and the
    instrument's limits and reads it back; every call is an event in the run. Readings
    (``temperature_c``, ``setpoint_c``, ``current_a``, ``output_on``) are the latest poll.
    """

    def __init__(self, session: Session):
        self._s = session

    # -- latest readings -----------------------------------------------------------------
    @property
    def temperature_c(self) -> float:
        """The latest hot-end temperature reading, C."""
        return self._s._reading().temperature_c

    @property
    def setpoint_c(self) -> float:
        """The setpoint the controller reported at the latest poll, C."""
        return self._s._reading().setpoint_c

    @property
    def current_a(self) -> float:
        """The heater current at the latest poll, A."""
        return self._s._reading().current_a

    @property
    def output_on(self) -> bool:
        """Whether the output was on at the latest poll."""
        return bool(self._s._reading().output_on)

    def read(self) -> TECState:
        """A fresh reading from the controller (``TECState``), not waiting for the next poll."""
        return self._s._core.tec_call(lambda tec: tec.state())

    # -- settings ------------------------------------------------------------------------
    def set(self, temperature_c: float) -> float:
        """Set the setpoint (validated, read back) and switch the output on.

        Parameters
        ----------
        temperature_c : float
            The setpoint, C.

        Returns
        -------
        float
            The setpoint read back from the controller, C.

        With ``tec.max_rise_c_per_min`` in the setup, a setpoint more than 5 C above the hot end
        is approached along a ramp at half that rate (full power would heat faster than the run's
        runaway guard allows); the call then returns when the setpoint is reached.

        Raises
        ------
        drivers.errors.LimitError
            Outside the setup's or the instrument's limits: nothing is sent (a ``tec_refused`` event).
        RunFailed
            The run has failed already.

        Examples
        --------
        >>> lab.tec.set(60.0)  # doctest: +SKIP
        60.0
        """
        max_rise = self._s._setup.tec.max_rise_c_per_min
        if max_rise is not None:
            self._s._check_setpoint(temperature_c)
            now = self._s._tec_call("set", {"setpoint_c": temperature_c}, lambda tec: tec.temperature_c())
            if temperature_c > now + SET_RAMP_ABOVE_C:  # full power would rise faster than the setup allows
                self.ramp(temperature_c, 0.5 * max_rise)
                return self._s._tec_call("set", {"setpoint_c": temperature_c}, lambda tec: tec.setpoint_c())

        def call(tec):
            readback = tec.set_setpoint_c(temperature_c)
            if not tec.output_on():
                tec.output(True)
            return readback

        readback = self._s._tec_call("set", {"setpoint_c": temperature_c}, call)
        self._s._event("setpoint", {"setpoint_c": readback, "output_on": True})
        return readback

    def ramp(self, to_c: float, rate_c_per_min: float) -> None:
        """Move the setpoint linearly to ``to_c`` at ``rate_c_per_min``; returns when it is there.

        The ramp starts from the current setpoint if the output is on, else from the measured
        temperature (so switching on never jumps to an old setpoint). The setpoint is sent as it
        moves by the controller's resolution, each validated and read back by the driver.

        Parameters
        ----------
        to_c : float
            The final setpoint, C (checked against the setup's ``tec.limits`` before the ramp starts).
        rate_c_per_min : float
            Ramp rate, C per minute (> 0).

        Raises
        ------
        ValueError
            ``to_c`` outside the limits, a rate that is not a positive number, or one above
            0.75 x ``tec.max_rise_c_per_min``.
        RunFailed
            The run failed during the ramp (an instrument fault, a write error).
        """
        to_c, rate = float(to_c), float(rate_c_per_min)
        self._s._check_setpoint(to_c)
        max_rise = self._s._setup.tec.max_rise_c_per_min
        if max_rise is not None and rate > RAMP_RATE_MARGIN * max_rise:
            raise ValueError(f"ramp rate {rate:g} C/min is too close to tec.max_rise_c_per_min = {max_rise:g} C/min: "
                             f"the controller's overshoot would trip the runaway guard; ramp at most "
                             f"{RAMP_RATE_MARGIN * max_rise:g} C/min")
        core = self._s._core

        def start(tec):
            on = tec.output_on()
            start_c = tec.setpoint_c() if on else self._s._clamp(tec.temperature_c())
            if not on:
                tec.set_setpoint_c(start_c)
                tec.output(True)
            return start_c

        from_c = self._s._tec_call("ramp", {"to_c": to_c, "rate_c_per_min": rate}, start)
        task = Ramp(from_c, to_c, rate, core.now_s, self._s._rig.tec.dialect.resolution_c)
        self._s._event("ramp", {"from_c": from_c, "to_c": to_c, "rate_c_per_min": rate})
        self._s._wait(task)
        self._s._event("setpoint", {"setpoint_c": to_c, "output_on": True})

    def wait_stable(self, within_c: float = 0.5, for_s: float = 30.0, timeout_s: float = 1800.0) -> float:
        """Wait until the hot end has stayed within ``within_c`` of the setpoint for ``for_s``.

        Parameters
        ----------
        within_c : float
            Half-width of the band around the setpoint, C.
        for_s : float
            How long the temperature must stay in the band, s of run time.
        timeout_s : float
            Give up after this long, s.

        Returns
        -------
        float
            Seconds of run time waited.

        Raises
        ------
        NotStableError
            Not stable within ``timeout_s`` (uncaught, it ends the run 'failed').
        RunFailed
            The run failed while waiting.
        """
        core = self._s._core
        start = core.now_s
        task = Stable(within_c, for_s, timeout_s, start)
        self._s._wait(task)
        reading = task.last or self._s._reading()
        self._s._event("stable", {"setpoint_c": reading.setpoint_c, "temperature_c": reading.temperature_c,
                                  "within_c": within_c, "for_s": for_s, "waited_s": core.now_s - start})
        return core.now_s - start

    def off(self) -> None:
        """Switch the output off and confirm it by reading it back (retried); raises ``RunFailed`` if it stays on."""
        result = self._s._core.tec_call(lambda tec: heater_off(tec))
        self._s._event("output", {"output_on": not result.off, **result.to_detail()})
        if not result.off:
            exc = RuntimeError("the TEC output did not switch off")
            self._s._core.fail(exc)
            raise RunFailed(self._s._core.reason) from exc
