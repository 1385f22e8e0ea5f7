"""The one helper for what a test needs (tests/conftest.py ``require``): a skip here, a failure under ``CI=true``."""

from __future__ import annotations

import pytest

from tests.conftest import require, require_shared


@pytest.mark.parametrize("ci,outcome", [("", pytest.skip.Exception), ("false", pytest.skip.Exception),
                                        ("true", pytest.fail.Exception), ("TRUE", pytest.fail.Exception)])
def test_missing_skips_outside_ci_and_fails_under_ci(ci, outcome, monkeypatch, tmp_path) -> None:
    monkeypatch.setenv("CI", ci)
    require(True, "never raised")
    require("/usr/bin/tool", "a path found: present")
    for absent in (False, None, "", []):
        with pytest.raises(outcome, match="the tool is not installed"):
            require(absent, "the tool is not installed")
    with pytest.raises(outcome, match="shared data not found"):
        require_shared(tmp_path / "missing")
    assert require_shared(tmp_path) == tmp_path


def test_under_ci_the_reason_says_so(monkeypatch) -> None:
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match=r"^CI=true but ray is not installed"):
        require(False, "ray is not installed")
