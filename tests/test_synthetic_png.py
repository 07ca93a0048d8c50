"""The synthetic writer's fast PNG encoding is lossless: the files hold exactly the rendered frames."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vodrnn.datasets.kitti import Sequence, kitti_camera
from vodrnn.datasets.synthetic import DEFAULT, load_kitti_trajectory, render_sequence, write_sequence


def test_written_images_are_the_rendered_frames(tmp_path: Path) -> None:
    T = load_kitti_trajectory("07")
    cal, size = kitti_camera("07")
    frames = range(20, 23)
    write_sequence(tmp_path, "07", T, cal, size, DEFAULT, seed=2, frames=frames, source="KITTI ground truth 07")
    seq = Sequence(tmp_path, "07")
    rendered = [image for image, _ in render_sequence(T, cal, size, DEFAULT, 2, frames)]
    assert len(seq) == len(rendered) == 3
    for i, image in enumerate(rendered):
        np.testing.assert_array_equal(seq.image(i), image)
    # read as a dataset, the folder says that its frames are synthetic and where they come from
    from vodrnn.run.sources import KittiSource

    source = KittiSource(tmp_path, ["07"])
    assert source.description.endswith("(rendered by vodrnn synth, world seed 2: 07)")
    assert source.frames_origin("07", 0, 2) == "synthetic (vodrnn synth: KITTI ground truth 07), frames 20-22"
