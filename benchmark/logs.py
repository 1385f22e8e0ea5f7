"""Logging: every module logs to ``logging.getLogger(__name__)``; the commands show the project's messages.

Progress lines, stage summaries and identification tables are INFO records, dropped input rows are WARNING records
(never silent: without any configuration Python prints warnings to stderr). Every command
(``python -m benchmark ...`` and each module's ``cli_main``) calls :func:`configure_logging`, which prints the
project's records to stdout as plain lines; a library user configures :mod:`logging` as they like, and tests read the
records with pytest's ``caplog`` (``tests/conftest.py`` ``logs``).
"""

from __future__ import annotations

import logging
import sys

#: the project's top-level loggers (every module logs to ``logging.getLogger(__name__)``)
LOGGERS = ("benchmark", "identification", "learners", "reports")


class StdoutHandler(logging.StreamHandler):
    """Plain message lines to whatever ``sys.stdout`` is when a record is emitted."""

    def __init__(self) -> None:
        super().__init__(sys.stdout)
        self.setFormatter(logging.Formatter("%(message)s"))

    @property
    def stream(self):
        return sys.stdout

    @stream.setter
    def stream(self, _value) -> None:
        pass


def configure_logging(level: int = logging.INFO) -> None:
    """The project's log messages (progress, stage summaries, dropped rows as warnings) to stdout as plain lines,
    for the commands; a library user configures :mod:`logging` as they like (warnings reach stderr regardless)."""
    for name in LOGGERS:
        lg = logging.getLogger(name)
        lg.setLevel(level)
        if not any(isinstance(h, StdoutHandler) for h in lg.handlers):
            lg.addHandler(StdoutHandler())
