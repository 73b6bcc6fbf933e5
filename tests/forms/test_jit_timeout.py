"""Every kernel a Segment compiles waits for a concurrent compilation instead of failing.

Two processes compiling the same form into the shared cache: the second waits for the first's
module up to the JIT ``timeout`` (dolfinx's default 10 s failed under load). Every form and
expression compiled by building a Segment, measuring its nucleus pressure and stresses and
evaluating its output fields must therefore pass :func:`spinefem.forms.mixed.jit_options`
(``timeout`` :data:`~spinefem.forms.mixed.JIT_TIMEOUT_S`). The test records the options of each
compilation at FFCx (the one entry of both forms and expressions, cached or not).
"""

from __future__ import annotations

import inspect
from pathlib import Path

import ffcx.codegeneration.jit as ffcx_jit
import pytest

from spinefem.config import load_config
from spinefem.forms.mixed import JIT_TIMEOUT_S, jit_options

ROOT = Path(__file__).resolve().parents[2]
COARSE = str(ROOT / "tests" / "data" / "coarse.toml")

#: Call sites (file: function) that still compile with dolfinx's default timeout; each must
#: pass ``jit_options=jit_options(kernel_flags=False)`` (or the formulation's options). The test
#: fails when this list is not exactly the call sites found, so it is kept current.
PENDING: set[str] = set()


def _call_site() -> str:
    """The innermost frame in spinefem's sources (spinefem/, geometry/, forms/)."""
    for frame in inspect.stack()[2:]:
        path = Path(frame.filename).resolve()
        for top in ("spinefem", "forms", "geometry"):
            if path.is_relative_to(ROOT / top):
                return f"{path.relative_to(ROOT)}: {frame.function}"
    return "outside spinefem"


@pytest.fixture
def compilations(monkeypatch):
    """(kind, call site, timeout) of every FFCx compilation while the fixture is active."""
    seen: list[tuple[str, str, float]] = []
    for kind in ("forms", "expressions"):
        original = getattr(ffcx_jit, f"compile_{kind}")

        def record(*args, _original=original, _kind=kind, **kwargs):
            seen.append((_kind, _call_site(), kwargs.get("timeout", 10)))
            return _original(*args, **kwargs)

        monkeypatch.setattr(ffcx_jit, f"compile_{kind}", record)
    return seen


def test_jit_options_keep_the_timeout():
    assert jit_options()["timeout"] == JIT_TIMEOUT_S == 600
    assert jit_options(kernel_flags=False) == {"timeout": JIT_TIMEOUT_S}
    # a caller's cache directory comes on top, not instead
    assert jit_options({"cache_dir": "/tmp/x"})["timeout"] == JIT_TIMEOUT_S


@pytest.mark.serial
def test_segment_compiles_with_the_long_timeout(compilations):
    from spinefem.measures.disc import DiscMeasures
    from spinefem.segment import Segment

    seg = Segment(load_config(COARSE), segment="L4-L5", stage="intact")
    seg.nucleus_pressure()
    seg.update_fields()
    disc = DiscMeasures(seg, path_points=5)
    disc.nucleus_stress()
    disc.stress_path()
    assert len(compilations) >= 5
    assert {"forms", "expressions"} <= {kind for kind, _, _ in compilations}
    short = {site for _, site, timeout in compilations if timeout < JIT_TIMEOUT_S}
    assert short == PENDING, (
        f"call sites without the JIT timeout: {sorted(short - PENDING)}; "
        f"fixed (remove from PENDING): {sorted(PENDING - short)}")
