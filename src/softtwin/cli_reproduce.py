"""CLI commands of the paper's speed search: ``train-q`` and ``reproduce``."""

from __future__ import annotations

from .cli import app  # noqa: F401  (commands register on this app)
