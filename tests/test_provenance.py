"""The code that produced a result: its source digest enters every cache fingerprint."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import vodrnn
from vodrnn.provenance import describe, git_commit, source_digest

_PRINT = ("from vodrnn.provenance import describe, source_digest; from vodrnn.run.cache import fingerprint; "
          "print(source_digest(), fingerprint({'vo': 1}), describe(), sep='|')")


def _in_copy(root: Path) -> list[str]:
    out = subprocess.run([sys.executable, "-c", _PRINT], cwd=root, env={**os.environ, "PYTHONPATH": str(root)},
                         capture_output=True, text=True, check=True)
    return out.stdout.strip().split("|")


def test_any_change_of_the_code_changes_the_fingerprints(tmp_path):
    package = tmp_path / "vodrnn"
    shutil.copytree(Path(vodrnn.__file__).parent, package, ignore=shutil.ignore_patterns("__pycache__"))
    digest, key, text = _in_copy(tmp_path)
    assert digest == source_digest()  # the same files give the same digest, wherever they are
    assert text == f"vodrnn {vodrnn.__version__} (source {digest[:12]})"  # a copy outside git: no commit
    world = package / "datasets" / "synthetic" / "world.py"
    original = world.read_text()
    world.write_text(original + "\n# a changed world\n")
    changed_digest, changed_key, _ = _in_copy(tmp_path)
    assert changed_digest != digest and changed_key != key
    world.write_text(original)
    assert _in_copy(tmp_path)[:2] == [digest, key]
    shipped = package / "data" / "kitti_poses.npz"  # the trajectories a synthetic source renders along
    shipped.write_bytes(shipped.read_bytes() + b"\0")
    assert _in_copy(tmp_path)[0] != digest


def test_a_checkout_names_its_commit_and_an_installed_copy_none():
    root = Path(vodrnn.__file__).parent
    try:
        subprocess.run(["git", "-C", str(root), "ls-files", "--error-unmatch", "__init__.py"],
                       capture_output=True, check=True)
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):  # installed (pip install .), not a checkout
        assert git_commit() is None and "commit" not in describe()
        return
    commit = git_commit()
    assert commit is not None and commit.removesuffix("+changes") == head
    assert f"commit {commit})" in describe()


@pytest.mark.skipif(shutil.which("git") is None, reason="git is not installed")
def test_a_new_untracked_module_marks_the_commit_as_changed(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(Path(vodrnn.__file__).parent, src / "vodrnn", ignore=shutil.ignore_patterns("__pycache__"))
    (tmp_path / ".gitignore").write_text("__pycache__/\n")

    def git(*args):
        subprocess.run(["git", "-C", str(tmp_path), "-c", "user.name=t", "-c", "user.email=t@t", *args],
                       capture_output=True, check=True)

    def commit_seen():
        return subprocess.run([sys.executable, "-c", "from vodrnn.provenance import git_commit; print(git_commit())"],
                              env={**os.environ, "PYTHONPATH": str(src)}, capture_output=True, text=True,
                              check=True).stdout.strip()

    git("init", "-q")
    git("add", ".")
    git("commit", "-q", "-m", "copy")
    assert not commit_seen().endswith("+changes")
    (src / "vodrnn" / "extra.py").write_text("X = 1\n")  # what source_digest() counts, git does not track
    assert commit_seen().endswith("+changes")


def test_the_code_stamp_does_not_hide_any_key_of_the_description():
    from vodrnn.run.cache import fingerprint

    keys = ("source", "vodrnn", "code", "description")
    assert len({fingerprint({key: 1}) for key in keys} | {fingerprint({key: 2}) for key in keys}) == 2 * len(keys)


def test_a_rebuilt_artefact_names_what_differs():
    from vodrnn.run.cache import changes_text, differences

    saved = {"source": {"frames": [0, 5], "seed": 0, "images": "a" * 64}, "vo": {"fast_threshold": 30}}
    now = {"source": {"frames": (0, 10), "seed": 0, "images": "b" * 64}, "vo": {"fast_threshold": 30, "new": 1}}
    assert differences(saved, now) == ["source.frames [0, 5] -> [0, 10]",
                                       f"source.images {'a' * 20}... -> {'b' * 20}...", "vo.new (not set) -> 1"]
    assert differences(saved, {**saved, "source": {**saved["source"], "frames": (0, 5)}}) == []  # tuple == list
    assert changes_text(saved, now, most=2) == ("source.frames [0, 5] -> [0, 10], "
                                                f"source.images {'a' * 20}... -> {'b' * 20}... and 1 more")
