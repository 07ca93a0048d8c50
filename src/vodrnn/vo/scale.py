"""Scale providers: the length [m] of each VO step, which monocular VO cannot observe.

The paper's protocol uses the ground truth: the step length of pair (k-1, k) is
the norm of the translation of the ground-truth relative pose T_{k-1}^-1 T_k
(:class:`GroundTruthScale`, applied after the VO run).  Without ground truth,
:class:`CameraHeightScale` measures it online from the road and the known camera
height (:mod:`vodrnn.vo.ground`) and filters it over time.

Every step length of a VO log comes with a :class:`ScaleSource` code and a
confidence in [0, 1] (``VOLog.scale_source``, ``VOLog.scale_confidence``).
"""

from __future__ import annotations

import abc
import enum
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from vodrnn.datasets import CAMERA_HEIGHT_M
from vodrnn.geometry import relative_poses, rotvec_to_matrix
from vodrnn.vo.ground import DOWN, fit_road, road_homography, within_tilt
from vodrnn.vo.road import RoadTracker


class ScaleSource(enum.IntEnum):
    """Where the step length of a frame pair came from.

    GROUND_TRUTH: the ground-truth relative pose (confidence 1).
    CONSTANT: a fixed length (no ground truth, no scale estimate; confidence 0).
    ROAD: the camera-height filter, updated by this pair's road measurement.
    PREDICTED: the camera-height filter's prediction alone: no road measurement
        (no road matches, a wall or a black frame) or one the filter rejected;
        the speed of the previous frames is kept.  Before the filter's first
        measurement there is no speed: the online step is 0 m (confidence 0), and
        a whole run's log gives those first pairs the first measured step
        (:func:`fill_start`).
    STANDSTILL: the VO saw no parallax (the car stood still): a step of 0 m
        (confidence 1), and the filter starts again from the next measurement.
    """

    GROUND_TRUTH = 0
    CONSTANT = 1
    ROAD = 2
    PREDICTED = 3
    STANDSTILL = 4


class ScaleProvider(abc.ABC):
    """Gives the step length [m] between two dataset frames."""

    @abc.abstractmethod
    def scale(self, prev_frame: int, frame: int) -> float:
        """Length [m] of the camera displacement from ``prev_frame`` to ``frame``."""

    def scales(self, frames: NDArray[np.int64]) -> NDArray[np.float64]:
        """(N-1,) step lengths [m] of consecutive pairs of ``frames`` (N,)."""
        return np.array([self.scale(int(a), int(b)) for a, b in zip(frames[:-1], frames[1:])],
                        dtype=np.float64)


class GroundTruthScale(ScaleProvider):
    """Step length from ground-truth poses (N, 4, 4) T_wc indexed by dataset frame."""

    name = "ground_truth"

    def __init__(self, poses: NDArray[np.float64]) -> None:
        self.poses = np.asarray(poses, dtype=np.float64)

    def scale(self, prev_frame: int, frame: int) -> float:
        """See :meth:`ScaleProvider.scale`: the length [m] of the translation of ``T_prev^-1 T_frame``."""
        rel = relative_poses(self.poses[[prev_frame, frame]])[0]
        return float(np.linalg.norm(rel[:3, 3]))


class ConstantScale(ScaleProvider):
    """The same step length [m] for every pair (for sequences without ground truth)."""

    name = "constant"

    def __init__(self, step: float = 1.0) -> None:
        self.step = float(step)

    def scale(self, prev_frame: int, frame: int) -> float:
        """See :meth:`ScaleProvider.scale`: ``step`` [m], whatever the frames."""
        return self.step


@dataclass(frozen=True)
class ScaleStep:
    """The step length of one pair and where it came from.

    Attributes
    ----------
    scale : step length [m]; source : a :class:`ScaleSource`;
    confidence : 1 - (relative standard deviation of the step) / :data:`ZERO_CONFIDENCE_REL_SD`,
        clipped to [0, 1].
    """

    scale: float
    source: ScaleSource
    confidence: float


#: A step whose relative standard deviation reaches this has confidence 0.
ZERO_CONFIDENCE_REL_SD = 0.1


def confidence(sd: float, scale: float) -> float:
    """Confidence in [0, 1] of a step length ``scale`` [m] with standard deviation ``sd`` [m]."""
    rel = sd / max(scale, 1e-3)  # near a standstill the absolute sd is what matters
    return float(min(max(1.0 - rel / ZERO_CONFIDENCE_REL_SD, 0.0), 1.0))


class CameraHeightScale:
    """Online step length from the camera height over the road, filtered over time.

    Each pair's road fit (:func:`~vodrnn.vo.ground.fit_road`) measures the step
    length; a Kalman filter with a constant-speed model combines the measurements:
    the speed may change by ``accel_sd`` [m/frame] a frame (1 sd; the frame-to-frame
    change of KITTI's ground-truth step lengths over 00-10 has a sd of 0.016 m, i.e.
    1.6 m/s^2 at 10 Hz, GPS/INS jitter included), each measurement has its fit's standard
    deviation plus :data:`MODEL_REL_SD` of model error (a road that is not a plane,
    a slightly wrong height).  A measurement further than :data:`GATE_SD` standard
    deviations from the prediction is rejected (a car or kerb taken for the road).
    Without an accepted measurement the step is the prediction, the last speed
    (:attr:`ScaleSource.PREDICTED`), whose variance grows every frame, so that the
    gate widens and a real change of speed is taken up after a few frames.  The
    filter restarts from the measurements only when :data:`RESTART_AFTER` precise
    ones in a row were rejected and lie on one straight line of speed against frame
    (a constant acceleration) within :data:`MODEL_REL_SD` plus ``accel_sd``: a bad start,
    or a braking the filter lost after one wrong measurement (synthetic 08 frames
    395-410: a constant-speed filter whose gate widens by ``accel_sd`` a frame never
    catches up with a car braking at 3 m/s^2).  It restarts at the line's last value;
    one rejected measurement does not restart it, or a parked car filling the lower
    image for a frame or two would take over the speed.

    The filter starts from a measurement only if it is at least :data:`START_MIN_STEP` and
    its free plane looks like a road (within :data:`~vodrnn.vo.ground.MAX_TILT_DEG` of the
    down axis): a car ahead that covers the lane measures ~0 m when it keeps our speed and
    a plane tilted far beyond a road's when we close in on it, and a filter started there
    would gate out the real road when it appears.

    The road matches are the VO's own plus those of a :class:`~vodrnn.vo.road.RoadTracker`
    (the VO's strong corners are rare on asphalt).  The road normal used by the fit
    (a tilt of 1 deg changes the step by ~8-13 %) is the running mean (weighted by
    inliers, memory :data:`NORMAL_MEMORY` pairs) of the free fits, started at the
    camera's down axis, made perpendicular to the running mean of the VO's
    directions of travel of the pairs whose road measurement was accepted: a car moves
    parallel to the road, and those directions fix the pitch far better than one frame's
    road points do.  Before the first accepted pair the down axis is made perpendicular to
    the pair's own direction (the camera is pitched on the car: KITTI's by about 1 deg),
    so the first steps are only as good as the first pairs' directions: about 13 % of
    step per degree of pitch error (on the real snippet the default KLT VO's first steps
    are within 4 %; ORB's first pairs, up to 1.25 deg off, gave up to 16 %).

    Parameters
    ----------
    K : (3, 3) intrinsics [px].
    height : camera height above the road [m] (KITTI camera 0: 1.65).
    accel_sd : process noise of the speed [m/frame per frame].
    """

    #: Model error of one road measurement, relative to the step.
    MODEL_REL_SD = 0.03
    #: Rejection gate, in standard deviations of the innovation.
    GATE_SD = 3.0
    #: Relative sd of the first measurement (a single pair, possibly a bad one).
    START_REL_SD = 0.3
    #: The filter does not start from a shorter measured step [m] (0.2 m/s at 10 Hz): the VO saw
    #: parallax, so a road that does not move is either an object moving with the car (a car
    #: ahead or the bonnet over the lane: a texture pasted over the real snippet's lane measured
    #: 0.000-0.006 m) or a car standing while others cross its view; starting from it would gate
    #: out the real road when the car drives.  A car pulling away from a standstill (synthetic 07
    #: frames 718-731: 0.02-0.08 m a frame) starts the filter.
    START_MIN_STEP = 0.02
    #: Rejected precise measurements in a row, on one line within MODEL_REL_SD + accel_sd, that restart the filter.
    RESTART_AFTER = 6
    #: Memory of the road normal's running mean [pairs].
    NORMAL_MEMORY = 50.0
    #: The free normal is ill-determined on shorter steps [m] (near a standstill).
    MIN_STEP_FOR_NORMAL = 0.3

    name = "camera_height"

    def __init__(self, K: NDArray[np.float64], height: float = CAMERA_HEIGHT_M, accel_sd: float = 0.02) -> None:
        if not height > 0:
            raise ValueError(f"camera height {height} must be > 0 m")
        self.K = np.asarray(K, dtype=np.float64)
        self.height = float(height)
        self.accel_sd = float(accel_sd)
        self.road = RoadTracker(self.K, self.height)
        self.normal = DOWN.copy()
        self._normal_sum = np.zeros(3)
        self._direction_sum = np.zeros(3)
        self.speed: float | None = None  # filtered step length [m]
        self.variance = math.inf  # its variance [m^2]
        self._pairs = 0  # pairs seen (the time axis of the restart rule)
        self._rejected: list[tuple[int, float]] = []  # the last rejected precise measurements (pair, step [m])
        self._started = False  # the filter has had a speed in this sequence
        #: A road fit measured the road still (under START_MIN_STEP) before the filter's first
        #: start: the car may have stood, so :func:`fill_start` must not fill the pairs before it.
        self.road_still_at_start = False

    def start(self, image: NDArray[np.uint8]) -> None:
        """Take the first frame of the sequence (8-bit grayscale)."""
        self.road.process(image)

    def update(self, image: NDArray[np.uint8], prev: NDArray, cur: NDArray, rotvec: NDArray[np.float64],
               direction: NDArray[np.float64], ok: bool, standstill: bool = False) -> ScaleStep:
        """The step length of the pair (k-1, k).

        Parameters
        ----------
        image : frame k (8-bit grayscale).
        prev, cur : (M, 2) all matches of the VO on the pair [px] (M may be 0).
        rotvec : (3,) the VO's rotation increment (camera k in camera k-1) [rad].
        direction : (3,) the VO's unit displacement direction in camera k (zero if unknown:
            straight ahead is assumed).
        ok : the VO's estimate is its own (status OK): its direction may set the road normal
            (if the road measurement is accepted and the speed is at least
            :data:`MIN_STEP_FOR_NORMAL`).
        standstill : the VO saw no parallax (the car stood still): the step is 0 m and the
            filter forgets its speed (a filter that kept it would drive on at that speed, and
            gate out the road's 0 m measurements, for hundreds of frames).
        """
        self._pairs += 1
        if standstill:
            self.road.process(image)  # the next pair's road tracks start from this frame, unprimed
            self.speed, self.variance, self._rejected = None, math.inf, []
            return ScaleStep(0.0, ScaleSource.STANDSTILL, 1.0)
        d = np.asarray(direction, dtype=np.float64)
        d = d / np.linalg.norm(d) if np.any(d) else np.array([0.0, 0.0, 1.0])
        R = rotvec_to_matrix(rotvec).T
        road_prev, road_cur = self.road.process(image, None if self.speed is None else
                                                road_homography(self.K, R, -d * self.speed, self.normal, self.height))
        if self.speed is not None:
            self.variance += self.accel_sd ** 2
        decay = 1.0 - 1.0 / self.NORMAL_MEMORY
        # Before any direction of travel is known, the prior normal is made perpendicular to this
        # pair's: the camera is pitched on the car (KITTI's by about 1 deg), and the down axis
        # alone made every first step 10-22 % long on the real snippet.
        first = ok and not np.any(self._direction_sum)
        level = _perpendicular(self.normal, d) if first else None
        prior = level if level is not None and within_tilt(level) else self.normal
        p0, p1 = np.r_[np.reshape(prev, (-1, 2)), road_prev], np.r_[np.reshape(cur, (-1, 2)), road_cur]
        fit = fit_road(p0, p1, self.K, R, -d, self.height, prior, self.speed)
        if fit is not None and self.speed is None and (fit.step < self.START_MIN_STEP or fit.normal is None):
            # no start from a road that does not move (START_MIN_STEP) or from a plane that is not
            # a road's (a car ahead we close in on)
            self.road_still_at_start |= fit.step < self.START_MIN_STEP and not self._started
            fit = None
        if fit is not None and self._accept(fit.step, fit.step_sd, fit.step_sd < self.MODEL_REL_SD * fit.step):
            if ok and self.speed >= self.MIN_STEP_FOR_NORMAL:
                # Only where the road confirmed the motion: features on a car ahead that covers the
                # lane bias the VO's direction (the steps after one came out 4 % long, not 2 %).
                # The sign folded: a car reversing moves parallel to the road too (signed
                # directions would cancel in the sum and leave the normal to noise).
                self._direction_sum = decay * self._direction_sum + (d if d[2] >= 0 else -d)
            if fit.normal is not None and fit.step >= self.MIN_STEP_FOR_NORMAL:
                self._normal_sum = decay * self._normal_sum + fit.n_inliers * fit.normal
            self._update_normal()
            return ScaleStep(self.speed, ScaleSource.ROAD, confidence(math.sqrt(self.variance), self.speed))
        if self.speed is None:  # nothing measured yet: no motion
            return ScaleStep(0.0, ScaleSource.PREDICTED, 0.0)
        return ScaleStep(self.speed, ScaleSource.PREDICTED, confidence(math.sqrt(self.variance), self.speed))

    def _update_normal(self) -> None:
        """The running mean of the free normals, perpendicular to the mean direction of travel."""
        n = self._normal_sum if np.any(self._normal_sum) else DOWN
        level = _perpendicular(n, self._direction_sum) if np.any(self._direction_sum) else n / np.linalg.norm(n)
        if level is not None and within_tilt(level):
            self.normal = level

    def _accept(self, step: float, step_sd: float, precise: bool) -> bool:
        """Kalman update of the speed with one measurement [m]; False if it is gated out.

        ``precise``: the fit's own sd is below the model error; only such rejected
        measurements count towards a restart.
        """
        r = step_sd ** 2 + (self.MODEL_REL_SD * step) ** 2
        if self.speed is None:  # one pair may be wrong: the next ones may correct it at once
            self.speed, self.variance, self._started = step, r + (self.START_REL_SD * step) ** 2, True
            return True
        innovation = step - self.speed
        if innovation ** 2 > self.GATE_SD ** 2 * (self.variance + r):
            if precise:
                self._rejected = (self._rejected + [(self._pairs, step)])[-self.RESTART_AFTER:]
            restart = self._restart_speed()
            if restart is None:
                return False
            # precise measurements in a row agree with each other (on a line), not with the
            # filter: the filter is wrong (a bad first pair, or a braking it lost)
            self.speed, self.variance, self._rejected = restart, r, []
            return True
        self._rejected = []
        gain = self.variance / (self.variance + r)
        self.speed = max(self.speed + gain * innovation, 0.0)
        self.variance *= 1.0 - gain
        return True

    def _restart_speed(self) -> float | None:
        """The speed [m] to restart from: the last value of the straight line through the rejected
        precise measurements, or None when they are too few or off the line."""
        if len(self._rejected) < self.RESTART_AFTER:
            return None
        pair, step = np.array(self._rejected).T
        slope, intercept = np.polyfit(pair - pair[-1], step, 1)
        rms = float(np.sqrt(np.mean((step - (slope * (pair - pair[-1]) + intercept)) ** 2)))
        if rms > self.MODEL_REL_SD * float(np.mean(step)) + self.accel_sd:
            return None
        return max(float(intercept), 0.0)


def fill_start(steps: NDArray[np.float64], sources: NDArray[np.int64], moving: NDArray[np.bool_]) -> None:
    """Give the pairs before a run's first road measurement that measurement's step [m], in place.

    ``steps`` (M,) [m] and ``sources`` (M,) :class:`ScaleSource` codes of a whole run;
    ``moving`` (M,) the pairs with a direction of travel (a VO failure has none, and no step).
    The camera-height filter knows no speed before its first measurement and gives those
    pairs 0 m (``PREDICTED``, confidence 0), which a run started while driving gets wrong by
    the whole step; looking ahead, the first measured step is the better guess.  Only a
    leading run of ``PREDICTED`` pairs is filled (not pairs after a standstill, where the car
    starts from 0 m); their source and confidence stay as they were.  The caller must not
    fill where the road was seen still before the first measurement
    (:attr:`CameraHeightScale.road_still_at_start`: the car may have stood).
    """
    measured = np.flatnonzero(sources == ScaleSource.ROAD)
    if len(measured) and np.all(sources[:measured[0]] == ScaleSource.PREDICTED):
        lead = np.flatnonzero(moving[:measured[0]])
        steps[lead] = steps[measured[0]]


def _perpendicular(normal: NDArray[np.float64], direction: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """The unit vector of ``normal`` (3,) made perpendicular to ``direction`` (3,); None if they are parallel."""
    d = direction / np.linalg.norm(direction)
    n = normal - (normal @ d) * d
    length = float(np.linalg.norm(n))
    return n / length if length > 1e-9 else None
