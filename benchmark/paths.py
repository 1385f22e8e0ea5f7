"""Where the project lives: the repository root, the one anchor of every project-relative path (the unit cache's
code version, the default output folder, the regression references)."""

from __future__ import annotations

from pathlib import Path

#: the repository root (the folder holding ``pyproject.toml``)
REPO_ROOT = Path(__file__).resolve().parents[1]
