"""Errors and warnings raised by the statistics report."""

from __future__ import annotations


class ReportError(ValueError):
    """The input data cannot be analysed; the message names the file and the rule broken."""


class ReportWarning(UserWarning):
    """Data were dropped or an analysis was skipped; the count or reason is in the message."""
