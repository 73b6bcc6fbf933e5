"""The handling the fault-injection studies rely on, piece by piece and without a model: a
failed atomic write leaves the old file and no temporary; a damaged record or state file is found
and named; a full disk is exit 4 with one line from the command line."""

from __future__ import annotations

import errno
import json

import numpy as np
import pytest
from faulting import error_lines

from spinefem.checkpoint import unreadable_state
from spinefem.errors import EXIT_STORAGE, InputError, storage_message
from spinefem.io.outputs import atomic_write_text
from spinefem.study.store import CaseStore


def _full_disk(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


@pytest.mark.serial
def test_failed_atomic_write_keeps_the_old_file(tmp_path, monkeypatch):
    path = tmp_path / "summary.json"
    path.write_text("old")
    monkeypatch.setattr("os.fsync", _full_disk)
    with pytest.raises(OSError) as info:
        atomic_write_text(path, "new")
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(path)
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["summary.json"]  # no temporary left
    message = storage_message(info.value)
    assert message is not None and str(path) in message and "--resume" in message
    assert storage_message(FileNotFoundError(errno.ENOENT, "gone")) is None  # a bug, not space


@pytest.mark.serial
@pytest.mark.parametrize("content", [b'{"complete": tr', b"\x89\x00garbage", b"[1, 2]", b""])
def test_damaged_record_is_one_line(tmp_path, content):
    store = CaseStore(tmp_path, {"moment_Nm": 5.0})
    store.record_path("flexion").write_bytes(content)
    with pytest.raises(InputError) as info:
        store.read("flexion")
    message = str(info.value)
    assert "\n" not in message and str(store.record_path("flexion")) in message
    assert "delete it" in message and "without --resume" in message


@pytest.mark.serial
def test_damaged_state_file_is_found(tmp_path):
    state = tmp_path / "flexion.state2"
    state.mkdir()
    np.savez(state / "rank0of1.npz", z=np.arange(1000.0), dofs=np.array(1000))
    np.savez(state / "extra_rank0of1.npz", ref=np.arange(10.0))
    assert unreadable_state(state) is None
    data = (state / "rank0of1.npz").read_bytes()
    (state / "rank0of1.npz").write_bytes(data[: len(data) // 2])
    bad = unreadable_state(state)
    assert bad is not None and bad[0] == state / "rank0of1.npz"

    store = CaseStore(tmp_path, {"m": 1})
    record = {"complete": False, "params": {"m": 1}, "resume": {"state_dir": state.name}}
    store.record_path("flexion").write_text(json.dumps(record))
    with pytest.raises(InputError) as info:
        store.read_cases(["flexion"])
    assert str(state / "rank0of1.npz") in str(info.value) and "\n" not in str(info.value)
    record["resume"]["state_dir"] = "../elsewhere"  # a record must name a state beside it
    store.record_path("flexion").write_text(json.dumps(record))
    with pytest.raises(InputError):
        store.read_cases(["flexion"])


@pytest.mark.serial
def test_full_disk_is_exit_4_in_one_line(monkeypatch, capsys):
    import spinefem.commands.config as command
    from spinefem.cli import main

    def run(args):
        raise OSError(errno.ENOSPC, "No space left on device", "/results/summary.json")

    monkeypatch.setattr(command, "run", run)
    with pytest.raises(SystemExit) as info:
        main(["config", "show"])
    assert info.value.code == EXIT_STORAGE
    lines = error_lines(capsys.readouterr().err)
    assert len(lines) == 1 and "/results/summary.json: No space left on device" in lines[0]
