"""Fixtures of the fault-injection tests: uninterrupted reference runs (made once a session)."""

from __future__ import annotations

import pytest
from faulting import rom_args, spinefem


def _reference(tmp_path_factory: pytest.TempPathFactory, moment: float):
    out = tmp_path_factory.mktemp("reference") / "out"
    result = spinefem(rom_args(out, moment))
    assert result.returncode == 0, result.stderr
    return out


@pytest.fixture(scope="session")
def reference(tmp_path_factory):
    """The uninterrupted serial run of :func:`faulting.rom_args` to 5 N*m."""
    return _reference(tmp_path_factory, 5.0)


@pytest.fixture(scope="session")
def reference_10(tmp_path_factory):
    """The same to 10 N*m (longer, for a test that must catch the run midway)."""
    return _reference(tmp_path_factory, 10.0)
