"""Form compilation of the full segment's forms, cold and from the JIT cache.

Runs ``benchmarks/compile_forms.py`` (a fresh JIT cache directory, each measurement in a new
process) and prints both figures into the test log (see them with ``pytest -s``). The speed
targets (under 30 s cold, under 2 s cached) belong to the benchmark, which prints them; a test
only checks that both measurements happen and that the cache is used (a cached build is much
faster than a cold one), since wall times on shared cores are not a correctness property.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest


@pytest.mark.serial
def test_compile_cold_and_cached_are_measured_and_cache_is_used():
    script = Path(__file__).resolve().parents[2] / "benchmarks" / "compile_forms.py"
    run = subprocess.run([sys.executable, str(script)],
                         capture_output=True, text=True, check=True, timeout=600)
    print(run.stdout)
    times = {m.group(1): float(m.group(2))
             for m in re.finditer(r"(cold|cached)\s*:.*total ([0-9.]+) s", run.stdout)}
    assert set(times) == {"cold", "cached"}, run.stdout
    assert times["cached"] < 0.5 * times["cold"], times
