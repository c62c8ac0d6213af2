"""The exception tree. The CLI turns each into a one-line message and an exit status.

``InputError`` (exit 2): the input cannot be used as given (bad file, bad option, too few rays).
``DegenerateError`` (exit 1): the work ran, but the data cannot give what was asked; it carries
the evidence (singular values, null-space dimension, ...) as a JSON-ready dict.
"""

from __future__ import annotations


class GencamError(Exception):
    """Base of every error gencam reports to its user."""

    exit_code = 2


class InputError(GencamError, ValueError):
    """Bad usage or bad input: a missing column, a NaN, too few correspondences, ..."""

    exit_code = 2


class DegenerateError(GencamError):
    """The data cannot determine what was asked (e.g. ``--strict`` on a degenerate system).

    Parameters
    ----------
    message : str
        One line saying what is undetermined.
    evidence : dict, optional
        JSON-ready facts behind the verdict (singular values, null-space dimension, ...).
    result : dict, optional
        The JSON result that was computed anyway, printed by the CLI before exiting 1.
    """

    exit_code = 1

    def __init__(self, message: str, evidence: dict | None = None, result: dict | None = None):
        super().__init__(message)
        self.evidence = evidence or {}
        self.result = result
