"""Optional dependencies of the viz tests: skipped without them, unless CI requires them.

``pytest`` with only the ``test`` extra skips the viz tests cleanly.  CI installs the ``viz`` and
``docs`` extras and Chromium, and runs them with ``SMOOTHIK_REQUIRE_VIZ=1``: a missing piece is
then an error, never a silent skip (see also the hook in ``conftest.py``).
"""

from __future__ import annotations

import importlib
import os
from types import ModuleType

import pytest

REQUIRED = os.environ.get("SMOOTHIK_REQUIRE_VIZ") == "1"


def need(module: str) -> ModuleType:
    """Import ``module``; skip the test module without it (fail when REQUIRED)."""
    if REQUIRED:
        return importlib.import_module(module)
    return pytest.importorskip(module)


def need_chromium() -> tuple[str, str]:
    """Paths of Chromium and chromedriver; skip without them (fail when REQUIRED)."""
    from smoothik.viz.browser import BrowserNotFound, find_chromium

    try:
        return find_chromium()
    except BrowserNotFound as exc:
        if REQUIRED:
            pytest.fail(str(exc))
        pytest.skip(str(exc))
