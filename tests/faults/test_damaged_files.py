"""A record or saved state of a study, truncated or overwritten with garbage, then --resume: one
line that names the file and the way out, exit 2, and not one file on disk changed. The same
for a complete record that is valid JSON but has no states.

The damaged run is a rom study (coarse L4-L5 disc, flexion then extension, serially) killed once
extension saved its second mark: flexion.json is a complete case record, extension.json an
interrupted one pointing to extension.state1/, which holds the model state (rank0of1.npz).
Deleting the damaged file, as the message says, lets --resume end with the numbers of an
uninterrupted run.
"""

from __future__ import annotations

import json
import shutil
import signal

import pytest
from faulting import KILLER, error_lines, launch, numbers, rom_args, snapshot, spinefem

from spinefem.study.store import CaseStore

pytestmark = pytest.mark.serial  # runs spinefem as subprocesses of its own

DAMAGED = {"complete record": "flexion.json", "interrupted record": "extension.json",
           "saved state": "extension.state1/rank0of1.npz"}


@pytest.fixture(scope="module")
def killed(tmp_path_factory):
    """The study killed at extension's second mark (made once; tests damage copies of it)."""
    out = tmp_path_factory.mktemp("killed") / "out"
    result = launch([str(KILLER), "extension:1", "--", "-q", *rom_args(out)])
    assert result.returncode == -signal.SIGKILL, result.stderr[-2000:]
    record = CaseStore(out / "cases", {}).read("extension", check=False)
    assert record is not None and record["resume"]["state_dir"] == "extension.state1"
    assert (out / "cases" / DAMAGED["saved state"]).is_file()
    return out


def _damage(path, how):
    data = path.read_bytes()
    if how == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif how == "without states":  # valid JSON, but not the result it says it is
        record = json.loads(data)
        del record["states"]
        path.write_text(json.dumps(record))
    else:
        path.write_bytes(b"\x89garbage\x00" * 16)


@pytest.mark.parametrize("what, how", [
    *((what, how) for what in DAMAGED for how in ("truncated", "garbage")),
    ("complete record", "without states")])
def test_resume_refuses_a_damaged_file_and_changes_nothing(killed, tmp_path, what, how):
    out = tmp_path / "out"
    shutil.copytree(killed, out)
    target = out / "cases" / DAMAGED[what]
    _damage(target, how)
    before = snapshot(out)

    result = spinefem([*rom_args(out), "--resume"])

    assert result.returncode == 2, result.stderr
    lines = error_lines(result.stderr)
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    assert str(target) in lines[0] and "damaged" in lines[0], lines[0]
    assert "delete" in lines[0] and "without --resume" in lines[0], lines[0]
    assert snapshot(out) == before  # not one file changed (content or time), none added


def test_deleting_the_damaged_state_lets_resume_finish(killed, tmp_path, reference):
    """The way out the message gives: delete the state directory, and the case starts again."""
    out = tmp_path / "out"
    shutil.copytree(killed, out)
    _damage(out / "cases" / DAMAGED["saved state"], "truncated")
    result = spinefem([*rom_args(out), "--resume"])
    assert result.returncode == 2
    shutil.rmtree(out / "cases" / "extension.state1")

    result = spinefem([*rom_args(out), "--resume"])

    assert result.returncode == 0, result.stderr
    assert numbers(out) == numbers(reference)
