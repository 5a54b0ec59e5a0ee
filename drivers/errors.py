"""Exceptions raised by the hardware layer.

Every failure of an instrument is a `DriverError`; the command line prints its message as one
``error:`` line. Subclasses say what kind of failure it was, so a caller can react (the
acquisition loop ends a run ``failed`` on any of them).
"""


class DriverError(Exception):
    """An instrument refused, misunderstood or failed a request."""


class LimitError(DriverError, ValueError):
    """A requested value lies outside the instrument's (or the setup's) limits; never clipped."""


class ConfigError(DriverError, ValueError):
    """A driver was given an invalid argument (calibration table, coefficient, rate...).

    The message names the argument and the offending value.
    """


class CommError(DriverError):
    """No valid reply from an instrument, even after resynchronising and retrying."""


class IdentityError(DriverError):
    """The instrument that answered ``*IDN?`` is not the one the setup names."""


class TecFault(DriverError):
    """The TEC controller reports a fault, or behaves like one (output tripped, runaway).

    ``flags`` are the decoded condition flags (vocabulary of `drivers.tec.dialect.FLAGS`)
    that describe the fault; the message says in words what happened.
    """

    def __init__(self, message: str, flags: tuple[str, ...] = ()) -> None:
        super().__init__(message)
        self.flags = tuple(flags)
