"""Shared pytest configuration: headless plotting; on CI, missing optional dependencies fail.

Tests of the MPC, the agents, the Ray executor and the property tests skip themselves
(``pytest.importorskip``) when casadi, torch, stable-baselines3, PyYAML, Ray or hypothesis are
not installed, so that a user
with only the core package can run the rest. With ``CI=true`` (as ``.ci/run`` runs) such a
skip is an error instead: the session stops at the start if one of them is missing, and any
skip for a module that could not be imported is reported as a failure.
"""

from __future__ import annotations

import importlib.util
import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")

#: the optional dependencies the test suite needs on CI (extras ``mpc``, ``rl``, ``dev``, ``ray``)
OPTIONAL = (
    "casadi",
    "torch",
    "stable_baselines3",
    "sb3_contrib",
    "yaml",
    "hypothesis",
    "rl_zoo3",
    "ray",
)


def _ci() -> bool:
    return os.environ.get("CI") == "true"


def _import_skip(report) -> bool:
    """Whether a skipped report comes from a failed import (``pytest.importorskip``)."""
    if not report.skipped:
        return False
    longrepr = report.longrepr
    message = longrepr[2] if isinstance(longrepr, tuple) and len(longrepr) == 3 else str(longrepr)
    return "could not import" in message or "No module named" in message


def pytest_sessionstart(session) -> None:
    if not _ci():
        return
    missing = [name for name in OPTIONAL if importlib.util.find_spec(name) is None]
    if missing:
        raise pytest.UsageError(
            f"CI=true but optional test dependencies are missing: {', '.join(missing)} "
            '(install them with pip install -e ".[all,ray]")'
        )


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    outcome = yield
    report = outcome.get_result()
    if _ci() and _import_skip(report):
        report.outcome = "failed"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if _ci() and _import_skip(report):
        report.outcome = "failed"


@pytest.fixture
def reset_seeds(monkeypatch) -> list[int]:
    """Every seed an env's ``np_random`` is seeded with from now on (gymnasium's
    ``seeding.np_random`` spied on), in call order."""
    from gymnasium.utils import seeding

    seen: list[int] = []
    real = seeding.np_random

    def spy(seed=None):
        if seed is not None:
            seen.append(int(seed))
        return real(seed)

    monkeypatch.setattr(seeding, "np_random", spy)
    return seen
