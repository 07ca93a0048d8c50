import fcntl
import json
import os
import signal
import stat

import numpy as np
import pytest

from vodrnn.errors import InputError
from vodrnn.fileio import LOCK_NAME, atomic_path, folder_lock, write_json_atomic, write_text_atomic


@pytest.fixture(params=[0o022, 0o027])
def umask(request):
    old = os.umask(request.param)
    yield request.param
    os.umask(old)


def _mode(path):
    return stat.S_IMODE(path.stat().st_mode)


def test_outputs_get_the_mode_the_umask_gives(tmp_path, umask):
    expected = 0o666 & ~umask
    text, array = tmp_path / "sub" / "a.txt", tmp_path / "b.npz"
    write_text_atomic(text, "x\n")
    with atomic_path(array) as tmp:
        np.savez(tmp, a=np.zeros(3))
    assert _mode(text) == expected and _mode(array) == expected
    write_text_atomic(text, "y\n")  # overwriting keeps it too
    assert _mode(text) == expected and text.read_text() == "y\n"
    assert sorted(p.name for p in tmp_path.rglob("*") if p.is_file()) == ["a.txt", "b.npz"]


def test_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "a.txt"
    write_text_atomic(target, "old\n")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError
    assert target.read_text() == "old\n" and list(tmp_path.iterdir()) == [target]


def test_json_is_standard_with_null_for_figures_that_have_no_value(tmp_path):
    path = tmp_path / "r.json"
    write_json_atomic(path, {"t_rel": float("nan"), "r": [np.float32(1.5), np.inf, -np.inf], "n": np.int64(3),
                             "name": "09", "nested": ({"x": np.nan},)})

    def refuse(token):
        raise ValueError(f"non-standard JSON constant {token}")
    doc = json.loads(path.read_text(), parse_constant=refuse)
    assert doc == {"t_rel": None, "r": [1.5, None, None], "n": 3, "name": "09", "nested": [{"x": None}]}


def test_a_folder_lock_is_one_per_folder_nests_in_its_process_and_ends_with_the_block(tmp_path):
    folder = tmp_path / "new" / "run"
    with folder_lock(folder):
        with folder_lock(folder):  # nested in one process: the same lock
            pass
        # another holder (here a second open file description, as another process has) is refused
        fd = os.open(folder / LOCK_NAME, os.O_RDWR)
        try:
            with pytest.raises(BlockingIOError):
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        finally:
            os.close(fd)
        assert f"pid {os.getpid()} on " in (folder / LOCK_NAME).read_text()
    assert not (tmp_path / "new").exists()  # made for the lock and left empty: removed with it
    with folder_lock(folder):
        (folder / "log.npz").write_bytes(b"x")
    assert sorted(p.name for p in folder.iterdir()) == ["log.npz"]  # what the run wrote stays, the lock goes


def test_a_lock_file_left_by_a_killed_run_is_taken_over_and_one_that_is_no_file_is_one_line(tmp_path):
    (tmp_path / LOCK_NAME).write_text("pid 1 on elsewhere, since 2026-01-01T00:00:00Z\n")  # nobody holds it
    with folder_lock(tmp_path):
        assert f"pid {os.getpid()} on " in (tmp_path / LOCK_NAME).read_text()
    assert not (tmp_path / LOCK_NAME).exists() and tmp_path.is_dir()  # the folder was there before
    (tmp_path / LOCK_NAME).mkdir()
    with pytest.raises(InputError, match=r"cannot be locked for this run \(.*\.vodrnn\.lock: "):
        with folder_lock(tmp_path):
            pass


def test_a_folder_that_cannot_hold_a_lock_file_is_one_line_or_read_unlocked(tmp_path, monkeypatch):
    real_open = os.open

    def no_lock_file(path, flags, *args):  # as in a folder of another user's: none there, none can be made
        if str(path).endswith(LOCK_NAME):
            raise PermissionError(13, "Permission denied") if flags & os.O_CREAT else FileNotFoundError(2, "none")
        return real_open(path, flags, *args)

    def hung(*_):
        raise TimeoutError("folder_lock did not return")

    monkeypatch.setattr(os, "open", no_lock_file)
    previous = signal.signal(signal.SIGALRM, hung)
    signal.alarm(10)
    try:
        with pytest.raises(InputError, match=r"cannot be locked for this run \(.*\.vodrnn\.lock: Permission denied\)"):
            with folder_lock(tmp_path):
                pass
        ran = []
        with folder_lock(tmp_path, read_only=True):  # a block that only reads runs unlocked
            ran.append(True)
        assert ran == [True]
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
