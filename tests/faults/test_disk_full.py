"""A disk that fills up in the middle of a study: one line and exit 4, the completed cases kept
as they were, and --resume (space freed) ends with the numbers of an uninterrupted run.

``fail_write.py`` makes the atomic writer raise ENOSPC at a chosen write: the record of
extension's second mark (flexion complete, extension midway), or rom.csv (every case complete,
the tables not yet written), serially and on 2 ranks (where the rank that hit the full disk and
the one that did not agree on the exit).
"""

from __future__ import annotations

import pytest
from faulting import HERE, MPIRUN, error_lines, launch, numbers, rom_args, snapshot, spinefem

pytestmark = pytest.mark.serial  # runs spinefem as subprocesses of its own


@pytest.mark.parametrize(("ranks", "where"), [(1, "extension.json:2"), (1, "rom.csv:1"),
                                               (2, "extension.json:2")])
def test_full_disk_mid_study_then_resume(tmp_path, reference, ranks, where):
    """On 2 ranks extension is solved (and its record written) by rank 1 alone."""
    if ranks > 1 and not MPIRUN.exists():
        pytest.skip("no mpirun beside the Python executable")
    out = tmp_path / "out"
    result = launch([str(HERE / "fail_write.py"), where, "--", "-q", *rom_args(out)], ranks)

    assert result.returncode == 4, result.stderr[-2000:]
    lines = error_lines(result.stderr)
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    name = where.split(":")[0]
    assert "No space left on device" in lines[0] and name in lines[0], lines[0]
    assert "--resume" in lines[0], lines[0]
    assert not (out / "rom.csv").exists()
    assert not [p.name for p in out.rglob("*") if ".tmp" in p.name]  # no half-written file
    kept = {k: v for k, v in snapshot(out).items() if k == "cases/flexion.json"}
    assert kept, "flexion completed before the disk filled up"

    resumed = spinefem([*rom_args(out), "--resume"], ranks)

    assert resumed.returncode == 0, resumed.stderr
    assert numbers(out) == numbers(reference)
    # the completed case was kept as it was, not solved again
    assert {k: v for k, v in snapshot(out).items() if k in kept} == kept
