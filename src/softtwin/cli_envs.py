"""CLI commands of the learning environments: ``animate``."""

from __future__ import annotations

from .cli import app  # noqa: F401  (commands register on this app)
