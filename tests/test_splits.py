"""Train/test splits: the paper split on the real KITTI ground truth, split files."""

import numpy as np
import pytest
from vodrnn.datasets.kitti import read_poses
from vodrnn.errors import InputError
from vodrnn.splits import PAPER_SPLIT, Part, get_split, load_split

# Test-part lengths of the paper's Table I [m].
TABLE_I = {"00": 1648, "02": 2108, "05": 958, "06": 491, "07": 238, "08": 1348, "09": 706, "10": 919}


def test_paper_test_parts_have_the_lengths_of_table_one(shipped_poses_dir):
    for part in PAPER_SPLIT.test:
        poses = read_poses(shipped_poses_dir / f"{part.sequence}.txt")
        first, stop = part.frame_range(len(poses))
        p = poses[first:stop, :3, 3]
        length = np.linalg.norm(np.diff(p, axis=0), axis=1).sum()
        assert abs(length - TABLE_I[part.sequence]) < 1.0, (part.sequence, length)


def test_paper_split_parts_and_rounding():
    assert {p.sequence for p in PAPER_SPLIT.train} == {"00", "02", "04", "05", "06", "07", "08", "09"}
    assert {p.sequence for p in PAPER_SPLIT.test} == {"00", "02", "05", "06", "07", "08", "09", "10"}
    train = next(p for p in PAPER_SPLIT.train if p.sequence == "00")
    test = next(p for p in PAPER_SPLIT.test if p.sequence == "00")
    assert train.frame_range(4541) == (0, 2725) and test.frame_range(4541) == (2725, 4541)
    frames = np.arange(100, 4541)  # a log that starts at frame 100
    tr, te = train.pair_mask(frames, 4541), test.pair_mask(frames, 4541)
    assert tr.sum() == 2725 - 100 - 1 and te.sum() == 4541 - 2725 - 1
    assert not (tr & te).any() and not tr[2725 - 100 - 1] and not te[2725 - 100 - 1]


def test_split_files_toml_and_json(tmp_path):
    toml = tmp_path / "s.toml"
    toml.write_text('name = "mine"\n[[train]]\nsequence = "03"\nstop = 0.5\n'
                    '[[test]]\nsequence = "03"\nstart = 0.5\n')
    split = get_split(str(toml))
    assert split.name == "mine"
    assert split.train == (Part("03", 0.0, 0.5),) and split.test == (Part("03", 0.5, 1.0),)
    js = tmp_path / "s.json"
    js.write_text('{"train": [{"sequence": "01"}], "test": [{"sequence": "02", "start": 0.2}]}')
    assert load_split(js).test == (Part("02", 0.2, 1.0),)
    bad = tmp_path / "bad.toml"
    bad.write_text('[[train]]\nsequence = "00"\nstart = 0.7\nstop = 0.2\n[[test]]\nsequence = "00"\n')
    with pytest.raises(InputError, match="bad.toml"):
        load_split(bad)
    broken = tmp_path / "broken.json"
    broken.write_text("{")
    with pytest.raises(InputError, match="broken.json"):
        load_split(broken)
    with pytest.raises(InputError, match="none.toml"):
        load_split(tmp_path / "none.toml")


@pytest.mark.parametrize("parts, message", [
    ('[[train]]\nsequence = "00"\nstop = 0.7\n[[test]]\nsequence = "00"\nstart = 0.6\n',
     r"train\[0\] \(00, 0-0.7\) and test\[0\] \(00, 0.6-1\) overlap: test frames would be trained on"),
    ('[[train]]\nsequence = "04"\n[[train]]\nsequence = "04"\nstart = 0.5\n[[test]]\nsequence = "10"\n',
     r"train\[0\] \(04, 0-1\) and train\[1\] \(04, 0.5-1\) overlap: their frames would count twice"),
])
def test_parts_that_share_frames_are_refused(tmp_path, parts, message):
    path = tmp_path / "overlap.toml"
    path.write_text(parts)
    with pytest.raises(InputError, match="overlap.toml: " + message):
        load_split(path)


def test_adjacent_parts_share_no_frame(tmp_path):
    path = tmp_path / "adjacent.toml"
    path.write_text('[[train]]\nsequence = "00"\nstop = 0.6\n[[test]]\nsequence = "00"\nstart = 0.6\n')
    split = load_split(path)
    n = 4541
    assert split.train[0].frame_range(n)[1] == split.test[0].frame_range(n)[0]


def test_a_json_split_gives_each_key_once(tmp_path):
    path = tmp_path / "s.json"
    path.write_text('{"train": [{"sequence": "04"}], "test": [{"sequence": "10", "start": 0.8}], '
                    '"train": [{"sequence": "10", "start": 0.8}]}')
    with pytest.raises(InputError, match=r"s.json: not a valid split file \(key 'train' given twice\)"):
        load_split(path)  # was: the second "train" taken without a word (TOML refuses it)
