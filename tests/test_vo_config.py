"""VOConfig: dict and TOML round trips."""

import pytest

from vodrnn.vo.config import PRESETS, VOConfig


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_round_trips(name, tmp_path):
    config = PRESETS[name]
    assert VOConfig.from_dict(config.to_dict()) == config
    path = tmp_path / "c.toml"
    path.write_text(config.to_toml())
    assert VOConfig.from_toml(path) == config
    path.write_text("[vo]\n" + config.to_toml())
    assert VOConfig.from_toml(path) == config


def test_invalid_values_are_rejected():
    with pytest.raises(ValueError):
        VOConfig(detector="surf")
    with pytest.raises(ValueError):
        VOConfig(grid=(0, 3))
    with pytest.raises(ValueError):
        VOConfig(detect_scale=1.5)
    with pytest.raises(ValueError, match=r"detect_scale 0.001 must be in \[0.1, 1\]"):
        VOConfig(detector="orb", detect_scale=0.001)  # resized to 1x0 px: an OpenCV error mid-run
