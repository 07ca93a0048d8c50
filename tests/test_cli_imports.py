"""Heavy libraries are imported where they are used: ``--help`` and ``eval`` stay light."""

import subprocess
import sys

import numpy as np

HEAVY = ("cv2", "moderngl", "matplotlib", "scipy")


def _loaded(code: str) -> list[str]:
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys\n"
                          f"print(' '.join(m for m in {HEAVY!r} if m in sys.modules))"],
                         capture_output=True, text=True, check=True)
    return out.stdout.split()


def test_help_loads_no_heavy_library():
    assert _loaded("from vodrnn.cli import build_parser\nbuild_parser().format_help()") == []
    code = "from vodrnn.cli import build_parser\nbuild_parser().format_help()\nimport sys\nprint('numpy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"  # not even numpy: the parser alone


def test_eval_loads_neither_opencv_nor_moderngl(tmp_path):
    from vodrnn.datasets.kitti import write_poses
    from vodrnn.geometry import make_pose

    poses = np.array([make_pose(np.eye(3), [0.0, 0.0, float(i)]) for i in range(20)])
    write_poses(tmp_path / "gt.txt", poses)
    write_poses(tmp_path / "est.txt", poses)
    loaded = _loaded(f"from vodrnn.cli import main\nassert main(['eval', '--gt', {str(tmp_path / 'gt.txt')!r}, "
                     f"'--est', {str(tmp_path / 'est.txt')!r}]) == 0")
    assert "cv2" not in loaded and "moderngl" not in loaded


def test_train_help_names_every_corrector_of_the_registry():
    from vodrnn.cli.train import CORRECTOR_NAMES
    from vodrnn.drnn.correctors import CORRECTORS

    assert CORRECTOR_NAMES == tuple(CORRECTORS)  # the help's list is the registry's, in its order


def test_synth_ground_truth_choices_are_the_streams():
    from vodrnn.cli import synth
    from vodrnn.datasets.synthetic import stream

    assert synth.GROUND_TRUTHS == stream.GROUND_TRUTHS
