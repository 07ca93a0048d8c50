"""VO configuration: one flat dataclass, serialisable to a dict (log header) and TOML (``--config``)."""

from __future__ import annotations

import dataclasses
import os
import tomllib
from dataclasses import dataclass
from typing import Any

from vodrnn.errors import InputError

#: Feature back ends (see :mod:`vodrnn.vo.features`).
DETECTORS = ("klt", "orb", "sift", "akaze")


@dataclass(frozen=True)
class VOConfig:
    """Parameters of the monocular VO.

    Attributes
    ----------
    detector : one of DETECTORS.
    n_features : target number of features per frame (spread over the grid).
    grid : (columns, rows) of the bucketing grid; each cell keeps its share of the
        strongest features so that they cover the image.
    corner : KLT corner detector, ``"fast"`` or ``"shi-tomasi"``.
    fast_threshold : FAST intensity threshold [grey levels] (KLT with FAST); halved,
        then quartered, on frames where it finds fewer than ``n_features`` corners.
    min_corner_distance : Shi-Tomasi minimum distance between corners [px].
    klt_window : Lucas-Kanade window side [px].
    klt_levels : pyramid levels above the full image.
    fb_threshold : forward-backward tracking error above which a track is dropped [px].
    detect_scale : descriptor back ends detect on the image resized by this factor
        (positions are mapped back to full resolution) [1].
    ratio : Lowe ratio test for descriptor matching (0 disables it).
    ransac_threshold : MSAC inlier threshold (Sampson distance) [px].
    ransac_confidence : MSAC confidence.
    ransac_max_iters : MSAC iteration cap.
    min_matches : fewer matches than this give TOO_FEW_MATCHES.
    min_inliers : fewer cheirality-checked inliers than this give DEGENERATE.
    min_parallax : median match displacement left after removing the best pure
        rotation; below this the translation is unobservable (duplicate frame,
        standstill, turning on the spot) and the pair is DEGENERATE [px].
    max_rotation_deg : increments rotating more than this are rejected (FALLBACK) [deg].
    low_parallax : below this parallax (after removing the pure rotation) the
        essential matrix is ill-conditioned [px]: its rotation is kept only if it
        agrees with the pure-rotation fit within ``max_rotation_disagreement_deg``,
        else the pair is DEGENERATE with the pure-rotation fit.
    max_rotation_disagreement_deg : see ``low_parallax`` [deg].
    max_rotation_change_deg : an increment differing from the previous one by more
        than this is rejected (FALLBACK) [deg]; KITTI's ground truth changes by at
        most 2.5 deg from one frame to the next.
    max_direction_change_deg : a translation direction turning by more than this from
        the previous measured one (a car's direction of travel in the camera frame changes by a
        few degrees a frame) marks an MSAC estimate on the wrong side of the
        rotation-translation ambiguity: it is refitted from the previous increment
        (:func:`~vodrnn.vo.motion.refine_from_prior`), and the pair is a FALLBACK if the
        refit jumps as well [deg].
    seed : seed of the MSAC sampler (runs are deterministic).
    """

    detector: str = "klt"
    n_features: int = 1500
    grid: tuple[int, int] = (12, 4)
    corner: str = "fast"
    fast_threshold: int = 30
    min_corner_distance: float = 8.0
    klt_window: int = 11
    klt_levels: int = 3
    fb_threshold: float = 1.0
    detect_scale: float = 1.0
    ratio: float = 0.0
    ransac_threshold: float = 0.5
    ransac_confidence: float = 0.999
    ransac_max_iters: int = 1000
    min_matches: int = 20
    min_inliers: int = 12
    min_parallax: float = 0.5
    max_rotation_deg: float = 10.0
    low_parallax: float = 3.0
    max_rotation_disagreement_deg: float = 0.5
    max_rotation_change_deg: float = 3.0
    max_direction_change_deg: float = 15.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.detector not in DETECTORS:
            raise ValueError(f"detector {self.detector!r} is not one of {DETECTORS}")
        if self.corner not in ("fast", "shi-tomasi"):
            raise ValueError(f"corner {self.corner!r} is not 'fast' or 'shi-tomasi'")
        if not 0.0 < self.detect_scale <= 1.0:
            raise ValueError(f"detect_scale {self.detect_scale} must be in (0, 1]")
        if self.n_features < 8 or min(self.grid) < 1:
            raise ValueError("n_features must be >= 8 and the grid at least 1x1")
        object.__setattr__(self, "grid", tuple(int(g) for g in self.grid))

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON/TOML-compatible dict (the grid as a list)."""
        d = dataclasses.asdict(self)
        d["grid"] = list(self.grid)
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "VOConfig":
        """Build from a dict; unknown keys or bad values raise ValueError."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise ValueError(f"unknown VO option(s): {', '.join(sorted(unknown))}")
        values = dict(data)
        if "grid" in values:
            values["grid"] = tuple(values["grid"])
        return cls(**values)

    def replace(self, **changes: Any) -> "VOConfig":
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    def to_toml(self) -> str:
        """TOML text of the configuration (flat ``key = value`` lines)."""
        lines = []
        for key, value in self.to_dict().items():
            if isinstance(value, str):
                lines.append(f'{key} = "{value}"')
            elif isinstance(value, list):
                lines.append(f"{key} = [{', '.join(str(v) for v in value)}]")
            else:
                lines.append(f"{key} = {value!r}")
        return "\n".join(lines) + "\n"

    @classmethod
    def from_toml(cls, path: str | os.PathLike[str]) -> "VOConfig":
        """Read a TOML file of options (flat, or under a ``[vo]`` table); errors name the file."""
        try:
            with open(path, "rb") as fh:
                data = tomllib.load(fh)
        except FileNotFoundError:
            raise InputError(f"{path}: configuration file not found") from None
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise InputError(f"{path}: cannot read configuration ({exc})") from None
        data = data.get("vo", data)
        try:
            return cls.from_dict(data)
        except (TypeError, ValueError) as exc:
            raise InputError(f"{path}: {exc}") from None


#: Named configurations measured in benchmarks/vo_speed.py.
PRESETS: dict[str, VOConfig] = {
    "default": VOConfig(),
    "fast": VOConfig(n_features=600),
    "orb": VOConfig(detector="orb", n_features=2000, ratio=0.8),
    "akaze": VOConfig(detector="akaze", n_features=2000, ratio=0.8),
    "sift": VOConfig(detector="sift", n_features=2000, ratio=0.8, detect_scale=0.5),
    "sift-full": VOConfig(detector="sift", n_features=2000, ratio=0.8),
}


def detector_preset(detector: str) -> VOConfig:
    """The preset configuration of a feature back end (``klt`` gives the default)."""
    if detector not in DETECTORS:
        raise ValueError(f"detector {detector!r} is not one of {DETECTORS}")
    return PRESETS["default" if detector == "klt" else detector]
