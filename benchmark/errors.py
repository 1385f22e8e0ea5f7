"""The configuration error, in a module of its own so that the dataset plugins, which check their own settings, need
not import :mod:`benchmark.config` (which imports them)."""

from __future__ import annotations


class ConfigError(ValueError):
    """A configuration problem; the message says which key and what was expected."""
