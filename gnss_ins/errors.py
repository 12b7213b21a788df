"""The exception tree of gnss-ins.

Every error the library raises on purpose derives from :class:`GnssInsError`. There is one
class per failure domain; each message says what was wrong (with the value), what was
expected, and how to fix it. The CLI turns any of these into one line on stderr and exit
status 2; anything else is a bug and keeps its traceback.
"""

from __future__ import annotations


class GnssInsError(Exception):
    """Root of every error gnss-ins raises on purpose."""


class InputError(GnssInsError):
    """An input path is missing, unreadable, or of a kind we do not read."""


class BagError(InputError):
    """A bag file is empty, truncated, corrupted, or lacks message definitions."""


class CsvError(InputError):
    """A CSV file has an unknown layout or rows that cannot be parsed."""


class TopicError(GnssInsError):
    """A needed stream (IMU, magnetometer, GPS) is missing or ambiguous."""


class TimestampError(GnssInsError):
    """Time stamps go backwards, repeat, or cannot be put on one time base."""


class RawLineError(GnssInsError):
    """Raw `$VNYMR` / `$GPGGA` lines fail checksums or disagree with decoded fields."""


class ConfigError(GnssInsError):
    """A config file has an unknown key or a bad value."""


class CalibrationError(GnssInsError):
    """A calibration cannot be computed from the data given."""


class SolverError(GnssInsError):
    """The estimator failed to converge or was given an ill-posed problem."""


class DriverError(GnssInsError):
    """A serial device could not be opened, configured, or read."""


class OutputError(GnssInsError):
    """An output cannot be written (exists already, its folder is missing, read-only or full)."""


class OutputWriteError(OutputError):
    """Writing an output failed midway (a full disk, a folder gone read-only, an I/O error)."""
