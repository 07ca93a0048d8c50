"""Imaging nuisances: the ways a real camera differs from the ideal one the VO assumes.

Each parameter is an error source the paper names or that a real KITTI camera has,
with its physical cause:

- ``focal_scale``, ``principal_offset_px``: the true intrinsics used for rendering
  differ from the nominal ones written to calib.txt, by the amount a real
  checkerboard calibration leaves (focal length ~0.5-1 %, principal point a few px).
  The signs of ``DEFAULT``'s come from the only trace of KITTI's own calibration
  error: in the turns of real 01 and 10 (frames 12-50, figures of issue 11) the VO
  underestimates the yaw by 0.3-1 % and turns ~0.6 % of it into negative roll; a
  focal length 0.5 % shorter than nominal and a principal point 3 px lower do that
  (a focal 0.8 % longer and 1.8 px higher, as before, gave the opposite signs).
- ``radial_k1``, ``radial_k2``: small lens distortion left unmodelled after
  rectification (KITTI images are rectified; residual distortion remains).
- ``noise_read_dn``, ``noise_shot``: sensor read noise [DN] and photon shot noise
  (variance ``noise_shot * I`` for intensity I [DN]) -> feature-detection noise.
- ``exposure_time_s``, ``blur_taps``: motion blur from the camera's translation and
  rotation during the exposure (KITTI's Flea2 shutter time was adjusted dynamically up to
  2 ms, Geiger et al. 2013); ``blur_taps`` samples along each pixel's path.
- ``gain_log_sigma``, ``gain_correlation_frames``: auto-exposure/gain changing with
  scene brightness (sun and shade), an AR(1) process on the log gain (sigma at most 2).
- ``vignetting``: relative light fall-off at the image corners (lens optics), 0 to 1.
- ``haze_distance_m``: aerial perspective: light scattered by the air between the
  scene and the camera lowers the contrast of distant objects by 1/e over this
  distance (0 = clear air), so distant facades give fewer strong corners.  KITTI
  was recorded in clear weather (visibility of kilometres), so ``DEFAULT`` leaves
  it at 0; it is there for misty variants.
- ``moving_cars_per_km``: oncoming vehicles, the independently moving objects that
  create wrong associations (outliers) for the essential-matrix estimate.
- ``gt_rotation_noise_deg``: KITTI's ground truth is not the true pose but what its
  GPS/IMU unit (OXTS RT3003) measured: each pose's orientation carries its own small
  error, white from frame to frame, about the camera x, y, z axes (pitch, yaw, roll)
  [deg, 1 sigma].  The renderer uses the true poses; the poses the stream yields and
  the writer writes carry this error, so a VO's per-frame error against "ground
  truth" shows it as real KITTI does.  Measured on the real snippet (06, frames
  12-50): the real per-frame roll error alternates in sign (lag-1 autocorrelation
  -0.61, -0.5 for white pose noise) with sd 0.013 deg = sqrt(2) x 0.009 deg; pitch
  (sd 0.014 deg, lag-1 -0.30) is half GT noise; yaw (lag-1 +0.08) shows none.

``DEFAULT`` is the realistic set (the parameters to tune against real KITTI once
the VO exists); ``NONE`` is the ideal pinhole camera in a static world.
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from vodrnn.errors import InputError
from vodrnn.geometry import rotvec_to_matrix
from vodrnn.tables import from_table, to_table


#: Most samples along a pixel's path during the exposure: one per half pixel of path, so 64 cover
#: a blur of 32 px (the shader unrolls its loop to this many).
MAX_BLUR_TAPS = 64

#: Largest ``gain_log_sigma``: a gain that varies by a factor e^2 (7.4) at one sigma already
#: saturates or blackens whole frames; far beyond it exp() overflows.
MAX_GAIN_LOG_SIGMA = 2.0

#: Most oncoming cars a kilometre: bumper to bumper (about 5 m a car) in both lanes. More would
#: only fill memory with meshes.
MAX_MOVING_CARS_PER_KM = 400.0


@dataclass(frozen=True)
class Nuisances:
    """Imaging nuisance parameters (see the module docstring for the physics of each)."""

    focal_scale: float = 1.0
    principal_offset_px: tuple[float, float] = (0.0, 0.0)
    radial_k1: float = 0.0
    radial_k2: float = 0.0
    noise_read_dn: float = 0.0
    noise_shot: float = 0.0
    exposure_time_s: float = 0.0
    blur_taps: int = 1
    gain_log_sigma: float = 0.0
    gain_correlation_frames: float = 20.0
    vignetting: float = 0.0
    haze_distance_m: float = 0.0
    moving_cars_per_km: float = 0.0
    gt_rotation_noise_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        values = [getattr(self, f.name) for f in dataclasses.fields(self)]
        if not np.all(np.isfinite(np.hstack(values).astype(float))):
            raise ValueError("nuisance parameters must be finite")
        if self.focal_scale <= 0:
            raise ValueError(f"focal_scale must be > 0, got {self.focal_scale:g}")
        if not 1 <= self.blur_taps <= MAX_BLUR_TAPS:
            raise ValueError(f"blur_taps must be 1 to {MAX_BLUR_TAPS}, got {self.blur_taps}")
        negative = [k for k in ("noise_read_dn", "noise_shot", "exposure_time_s", "gain_log_sigma",
                                "gain_correlation_frames", "vignetting", "haze_distance_m",
                                "moving_cars_per_km") if getattr(self, k) < 0]
        if min(self.gt_rotation_noise_deg) < 0:
            negative.append("gt_rotation_noise_deg")
        if negative:
            raise ValueError(f"{', '.join(negative)} must be >= 0")
        if self.gain_log_sigma > MAX_GAIN_LOG_SIGMA:
            raise ValueError(f"gain_log_sigma {self.gain_log_sigma:g} is above {MAX_GAIN_LOG_SIGMA:g} (a gain "
                             f"varying by a factor {np.exp(MAX_GAIN_LOG_SIGMA):.1f} at one sigma)")
        if self.vignetting > 1:
            raise ValueError(f"vignetting {self.vignetting:g} is above 1 (the corners would get negative light)")
        if self.moving_cars_per_km > MAX_MOVING_CARS_PER_KM:
            raise ValueError(f"moving_cars_per_km {self.moving_cars_per_km:g} is above {MAX_MOVING_CARS_PER_KM:g} "
                             "(a standing queue in every lane of a two-lane road)")

    def true_intrinsics(self, K: NDArray[np.float64]) -> NDArray[np.float64]:
        """The rendering (true) camera matrix from the nominal ``K`` (3, 3) [px]."""
        T = np.array(K, dtype=np.float64)
        T[0, 0] *= self.focal_scale
        T[1, 1] *= self.focal_scale
        T[0, 2] += self.principal_offset_px[0]
        T[1, 2] += self.principal_offset_px[1]
        return T

    def gains(self, n: int, seed: int) -> NDArray[np.float64]:
        """Exposure gain of frames 0..n-1 (stationary AR(1) on log gain, mean log gain 0)."""
        if self.gain_log_sigma == 0.0 or n == 0:
            return np.ones(n)
        rng = np.random.default_rng([seed, 31337])
        rho = float(np.exp(-1.0 / max(self.gain_correlation_frames, 1e-6)))
        eps = rng.standard_normal(n) * self.gain_log_sigma * np.sqrt(1.0 - rho ** 2)
        x = np.empty(n)
        x[0] = rng.standard_normal() * self.gain_log_sigma
        for k in range(1, n):
            x[k] = rho * x[k - 1] + eps[k]
        return np.exp(x)

    def measured_poses(self, poses: NDArray[np.float64], seed: int) -> NDArray[np.float64]:
        """The ground truth as the GPS/IMU unit reports it: ``poses`` (N, 4, 4) T_wc with each
        orientation turned by its own white error (``gt_rotation_noise_deg``, camera axes)."""
        sigma = np.radians(np.asarray(self.gt_rotation_noise_deg, dtype=np.float64))
        if not np.any(sigma) or len(poses) == 0:
            return np.array(poses, dtype=np.float64)
        noise = np.random.default_rng([seed, 27182]).standard_normal((len(poses), 3)) * sigma
        out = np.array(poses, dtype=np.float64)
        out[:, :3, :3] = out[:, :3, :3] @ rotvec_to_matrix(noise)
        return out

    def to_dict(self) -> dict[str, object]:
        """The parameters as a JSON/TOML-compatible dict (tuples as lists), e.g. for a cache key."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(self).items()}


#: The ideal camera in a static world.
NONE = Nuisances()

#: Realistic nuisances of a KITTI-like camera and street (to be tuned against real KITTI).
DEFAULT = Nuisances(
    focal_scale=0.995,
    principal_offset_px=(2.5, 3.0),
    radial_k1=-0.008,
    radial_k2=0.002,
    noise_read_dn=1.5,
    noise_shot=0.04,
    exposure_time_s=0.002,
    blur_taps=3,
    gain_log_sigma=0.08,
    gain_correlation_frames=20.0,
    vignetting=0.25,
    haze_distance_m=0.0,
    moving_cars_per_km=12.0,
    gt_rotation_noise_deg=(0.009, 0.002, 0.009),
)

PRESETS: dict[str, Nuisances] = {"default": DEFAULT, "none": NONE}


def load_nuisances(spec: str | os.PathLike[str]) -> Nuisances:
    """A preset name (``default``, ``none``) or a TOML file of parameters.

    The TOML file may set ``base = "default"`` or ``"none"`` (default: ``none``) and
    any field of :class:`Nuisances`; unknown keys and wrong types are errors.
    """
    if str(spec) in PRESETS:
        return PRESETS[str(spec)]
    path = Path(spec)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: nuisance file not found (or use 'default' / 'none')") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"{path}: cannot read nuisance TOML ({exc})") from None
    base_name = data.pop("base", "none")
    if not isinstance(base_name, str) or base_name not in PRESETS:
        raise InputError(f"{path}: base = {base_name!r}, expected 'default' or 'none'")
    return from_table(Nuisances, {**to_table(PRESETS[base_name]), **data}, str(path))
