"""The error types every twinrig layer raises.

They live in ``models`` (the bottom layer) so that planners, the simulator, the hardware
adapters and the CLI can all raise and catch the same family without importing upward.
The CLI prints ``str(error)`` of any :class:`TwinrigError` and exits with status 2; nothing
else should ever reach a user as a traceback.
"""

from __future__ import annotations


class TwinrigError(Exception):
    """Base of every error twinrig raises on purpose (bad input, infeasible request, ...)."""


class ParameterError(TwinrigError, ValueError):
    """A parameter is NaN, infinite, out of range or inconsistent with another one.

    The message names the parameter, its value, its unit and the rule it broke, e.g.
    ``a_max must be > 0 rad/s², got -1``.
    """


class InfeasibleError(TwinrigError):
    """A well-formed request that has no solution; the message says where (segment, time)."""


class FileFormatError(TwinrigError):
    """A plan folder, run folder, scene or locus file is missing or malformed."""
