"""VO configuration: one flat dataclass, serialisable to a dict (log header) and TOML (``--config``)."""

from __future__ import annotations

import dataclasses
import os
import tomllib
from dataclasses import dataclass
from typing import Any

from vodrnn.datasets import CAMERA_HEIGHT_M
from vodrnn.errors import InputError
from vodrnn.tables import from_table, to_table

#: Feature back ends (see :mod:`vodrnn.vo.features`).
DETECTORS = ("klt", "orb", "sift", "akaze")
#: Scale sources: ground truth (the paper protocol) or the camera height over the road.
SCALES = ("gt", "camera-height")
#: KITTI camera 0's height above the road [m]: the default of the camera-height scale.
KITTI_CAMERA_HEIGHT = CAMERA_HEIGHT_M
#: Smallest ``detect_scale``: a KITTI frame at a tenth is 124x37 px, as coarse as detection makes sense
#: (smaller images leave OpenCV's detectors nothing to work on, or no image at all).
MIN_DETECT_SCALE = 0.1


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
        (positions are mapped back to full resolution), 0.1 to 1 [1].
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
    three_view_gate_deg : a pair whose translation direction turns by more than this from
        the previous one is checked against three views (check 6a of
        :mod:`~vodrnn.vo.pipeline`): frame k posed on the points of the previous pair,
        and the better model of all three views' observations kept [deg].  Below a few
        degrees the check runs on ordinary frames (the direction's noise); 180 disables it.
    seed : seed of the MSAC sampler (runs are deterministic).
    prior_free_restarts : extra MSAC runs, seeded ``seed + 1``, ``seed + 2``, ..., on a
        pair whose previous direction is no prior for ``max_direction_change_deg`` (the
        first pair, one after a fallback or after a direction jump); the estimate of
        lowest MSAC cost (:func:`~vodrnn.vo.motion.msac_cost`) is kept.  Where a view is
        nearly degenerate the sampler's luck can put MSAC on the wrong side of the
        rotation-translation ambiguity, and no prior is there to catch it.
    scale : where the step lengths come from, one of SCALES: ``"gt"`` the ground
        truth (paper protocol), ``"camera-height"`` the road and the camera height
        (:class:`~vodrnn.vo.scale.CameraHeightScale`; no ground truth needed).
        ``"camera-height=H"`` is accepted and sets ``camera_height`` (which must then be left at
        its default or equal H).
    camera_height : camera height above the road [m] (``scale = "camera-height"``).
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
    three_view_gate_deg: float = 2.0
    seed: int = 0
    prior_free_restarts: int = 2
    scale: str = "gt"
    camera_height: float = KITTI_CAMERA_HEIGHT

    def __post_init__(self) -> None:
        object.__setattr__(self, "grid", tuple(int(g) for g in self.grid))
        scale, _, height = str(self.scale).partition("=")
        if scale not in SCALES or (height and scale != "camera-height"):
            raise ValueError(f"scale {self.scale!r} is not one of 'gt', 'camera-height', 'camera-height=H'")
        def check_height(value: Any, name: str) -> float:
            if isinstance(value, bool) or not (isinstance(value, (int, float)) and 0.1 <= value <= 10.0):
                raise ValueError(f"{name} {value!r} must be a number in [0.1, 10] m")
            return float(value)

        given = check_height(self.camera_height, "camera_height")
        if height:
            try:
                value = float(height)
            except ValueError:
                raise ValueError(f"scale {self.scale!r}: camera height {height!r} is not a number") from None
            if given not in (KITTI_CAMERA_HEIGHT, value):  # not left at its default
                raise ValueError(f"scale {self.scale!r} and camera_height {given:g} give two camera heights; "
                                 "give one of them")
            given = check_height(value, f"scale {self.scale!r}: camera height")
        object.__setattr__(self, "scale", scale)
        object.__setattr__(self, "camera_height", given)
        if self.detector not in DETECTORS:
            raise ValueError(f"detector {self.detector!r} is not one of {', '.join(DETECTORS)}")
        if self.corner not in ("fast", "shi-tomasi"):
            raise ValueError(f"corner {self.corner!r} is not 'fast' or 'shi-tomasi'")
        if not MIN_DETECT_SCALE <= self.detect_scale <= 1.0:
            raise ValueError(f"detect_scale {self.detect_scale} must be in [{MIN_DETECT_SCALE:g}, 1]")
        if self.n_features < 8 or len(self.grid) != 2 or min(self.grid) < 1:
            raise ValueError("n_features must be >= 8 and the grid at least 1x1")
        if not 0.0 < self.ransac_confidence < 1.0 or not 0.0 <= self.ratio < 1.0:
            raise ValueError("ransac_confidence must be in (0, 1) and ratio in [0, 1)")
        positive = ("fast_threshold", "klt_window", "fb_threshold", "ransac_threshold", "ransac_max_iters",
                    "max_rotation_deg", "max_rotation_change_deg", "three_view_gate_deg")
        not_negative = ("min_corner_distance", "klt_levels", "min_matches", "min_inliers", "min_parallax",
                        "low_parallax", "max_rotation_disagreement_deg", "seed", "prior_free_restarts")
        bad = [k for k in positive if getattr(self, k) <= 0] + [k for k in not_negative if getattr(self, k) < 0]
        if bad:
            raise ValueError(f"{', '.join(bad)} must be {'positive' if bad[0] in positive else '>= 0'}")
        if self.klt_window < 3:  # OpenCV's Lucas-Kanade needs a window of more than 2 px
            raise ValueError(f"klt_window must be >= 3 px, got {self.klt_window}")
        too_big = [k for k in ("seed", "ransac_max_iters") if getattr(self, k) >= 2 ** 31]
        if too_big:  # OpenCV takes them as C ints
            raise ValueError(f"{too_big[0]} must be below 2^31, got {getattr(self, too_big[0])}")

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON/TOML-compatible dict (the grid as a list).

        The scale options are left out at their defaults (ground truth), so that the
        dict, the cache key of VO logs, is the one of logs made before they existed.
        """
        d = to_table(self)
        if self.scale == "gt" and self.camera_height == KITTI_CAMERA_HEIGHT:
            del d["scale"], d["camera_height"]
        return d

    @classmethod
    def from_dict(cls, data: dict[str, Any], where: str = "VO configuration", section: str = "") -> "VOConfig":
        """Build from a table; unknown keys (with a close-match hint), wrong types or bad values
        raise :class:`InputError` naming ``where`` and ``section``."""
        return from_table(cls, data, where, section)

    def replace(self, **changes: Any) -> "VOConfig":
        """A copy with some fields changed; a ``scale = "camera-height=H"`` among them replaces the
        camera height too (unless ``camera_height`` is given beside it)."""
        if "=" in str(changes.get("scale", "")) and "camera_height" not in changes:
            changes["camera_height"] = KITTI_CAMERA_HEIGHT  # the default: the scale's H then sets it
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
        if "vo" in data:
            return cls.from_dict(data["vo"], str(path), "vo")
        return cls.from_dict(data, str(path))


#: Named configurations measured in benchmarks/vo_speed.py.
PRESETS: dict[str, VOConfig] = {
    "default": VOConfig(),
    # a 9 px Lucas-Kanade window: a third less CPU than 11 px, as accurate on the real snippet and on
    # synthetic 00/07 (benchmarks/vo_speed.py)
    "fast": VOConfig(n_features=600, klt_window=9),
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
