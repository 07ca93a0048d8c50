"""Correction one frame at a time, as the frames arrive (online use, nothing from the future).

:class:`OnlineCorrector` gives, frame by frame, the increments of the batch correction of a
whole sequence (:func:`vodrnn.drnn.correct.predict_runs`, used by ``vodrnn correct`` and the
experiment), equal to rounding (one row against M rows in BLAS: below 1e-16 rad as measured):
a frame the corrector may change (VO status OK, finite inputs) gets the corrector's prediction,
any other frame keeps the VO's increment and ends the run, and a corrector with a causal context
(``AffineCorrector`` with ``context_``: exponentially weighted means of the previous increments)
starts its context afresh at every run, as in training.
The context is carried as a state from frame to frame, so a step costs the same at frame
10 as at frame 10,000.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vodrnn.drnn.checks import require_fitted
from vodrnn.drnn.correctors import ROTATION_COLUMNS, AffineCorrector, Corrector

FloatArray = NDArray[np.float64]


class OnlineCorrector:
    """A fitted corrector applied frame by frame.

    Parameters
    ----------
    corrector : a fitted corrector (e.g. from :func:`~vodrnn.drnn.correctors.load_corrector`); anything
        else raises ValueError (NotFittedError for an unfitted one).

    Examples
    --------
    With the VO's :class:`~vodrnn.vo.pipeline.FrameResult` ``r`` of each new frame::

        x = np.concatenate([r.rotvec, r.moments])      # the 11 inputs (rotvec [rad], moments)
        xi = online.step(x, ok=r.status == FrameStatus.OK)
    """

    def __init__(self, corrector: Corrector) -> None:
        if not callable(getattr(corrector, "predict", None)):
            got = "None" if corrector is None else f"a {type(corrector).__name__}"
            raise ValueError(f"OnlineCorrector needs a fitted corrector (e.g. from load_corrector), got {got}")
        require_fitted(corrector, "fit_info_")
        self.corrector = corrector
        # the only correctors with a causal context: affine maps fitted with one
        self._affine = corrector if isinstance(corrector, AffineCorrector) and corrector.context_ else None
        self.reset()

    @property
    def _taus(self) -> tuple[float, ...]:
        """Time constants [frames] of the carried context (none without one)."""
        return () if self._affine is None else tuple(self._affine.context_)

    def reset(self) -> None:
        """Start a new sequence: the causal context forgets every frame seen."""
        self._context = np.zeros(3 * len(self._taus))

    def step(self, x: ArrayLike, ok: bool = True) -> FloatArray:
        """The corrected rotation increment (3,) [rad] of one frame.

        Parameters
        ----------
        x : (D,) the frame's inputs as in training: the VO's rotation increment [rad] first,
            then (for correctors that read them) the feature-motion moments.
        ok : whether the corrector may change this frame (VO status OK); a frame that is not
            keeps the VO's increment, ``x[:3]``, and the context starts again after it.
        """
        row = np.asarray(x, dtype=np.float64)
        if row.ndim != 1 or len(row) < len(ROTATION_COLUMNS):
            raise ValueError(f"step takes one frame's inputs (D,), the VO's rotation increment first, "
                             f"got shape {row.shape}")
        if not ok or not np.all(np.isfinite(row)):
            self.reset()
            return row[:3].copy()
        if self._affine is None:
            return self.corrector.predict(row[None])[0]
        out = self._affine.predict_with_context(row[None], self._context[None])[0]
        # c_k = (1 - a) c_{k-1} + a xi_{k-1}: the next frame's context includes this frame's increment
        xi = row[list(ROTATION_COLUMNS)]
        for j, tau in enumerate(self._taus):
            a = 1.0 / tau
            self._context[3 * j:3 * j + 3] = (1.0 - a) * self._context[3 * j:3 * j + 3] + a * xi
        return out
