"""The README's Python example runs as written (its two paths replaced by a dataset and a model)."""

import re
from pathlib import Path

import numpy as np

from vodrnn.drnn.correctors import make_corrector

README = Path(__file__).resolve().parents[1] / "README.md"


def test_online_example_runs(kitti_snippet, tmp_path):
    text = README.read_text(encoding="utf-8")
    block = re.search(r"<!-- online-example[^\n]*-->\n```python\n(.*?)```", text, re.S)
    assert block, "README.md has no online example block"
    rng = np.random.default_rng(0)
    X = np.hstack([rng.normal(0, 1e-2, (200, 3)), rng.normal(0, 1, (200, 8))])
    # trained long enough to be close to the identity map (trainbr's first steps are strongly
    # regularised), so that the end position below checks the steps, not the rotations
    make_corrector("drnn", epochs=30).fit(X, X[:, :3]).save(tmp_path / "drnn.npz")
    code = block.group(1).replace("KITTI_ROOT", str(kitti_snippet)).replace("RUN/models", str(tmp_path))
    scope: dict = {}
    exec(compile(code, str(README), "exec"), scope)
    pose, seq = scope["pose"], scope["seq"]
    assert np.all(np.isfinite(pose)) and np.allclose(pose[3], [0, 0, 0, 1])
    travelled = np.linalg.norm(pose[:3, 3])
    truth = np.linalg.norm(seq.poses[-1][:3, 3] - seq.poses[0][:3, 3])
    assert abs(travelled - truth) < 0.25 * truth  # metric steps from the road, no ground truth used
