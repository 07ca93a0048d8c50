"""The one frame-range type: frames A .. B-1 of a sequence, B open-ended until resolved.

Written ``A:B`` on the command line (either side may be empty: ``:B``, ``A:``) and
``[A, B]`` in configuration files; :meth:`FrameRange.resolve` checks it against the
number of frames a sequence really has and gives the ``range`` the stages use.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from vodrnn.errors import InputError


@dataclass(frozen=True)
class FrameRange:
    """Frames ``start`` .. ``stop - 1``; ``stop=None`` means to the end of the sequence."""

    start: int = 0
    stop: int | None = None

    def __post_init__(self) -> None:
        if self.start < 0 or (self.stop is not None and self.stop <= self.start):
            raise InputError(f"frames {self}: need 0 <= A < B")

    def __str__(self) -> str:
        return f"{self.start}:{'' if self.stop is None else self.stop}"

    @classmethod
    def parse(cls, text: str, option: str = "--frames") -> "FrameRange":
        """Parse ``"A:B"`` (frames A .. B-1, either side may be empty)."""
        start, sep, stop = text.strip().partition(":")
        try:
            if not sep:
                raise ValueError
            a, b = int(start) if start.strip() else 0, int(stop) if stop.strip() else None
        except ValueError:
            raise InputError(f"{option} {text!r}: expected A:B with whole numbers (frames A to B-1)") from None
        if a < 0 or (b is not None and b <= a):
            raise InputError(f"{option} {text!r}: need 0 <= A < B (frames A to B-1)")
        return cls(a, b)

    @classmethod
    def from_value(cls, value: Any, where: str) -> "FrameRange":
        """From a configuration value ``[A, B]`` (whole numbers); errors name ``where``."""
        if not (isinstance(value, list) and len(value) == 2
                and all(isinstance(v, int) and not isinstance(v, bool) for v in value)):
            raise InputError(f"{where}: frames must be [A, B], two whole numbers, got {value!r}")
        if not 0 <= value[0] < value[1]:
            raise InputError(f"{where}: frames {value!r} need 0 <= A < B")
        return cls(value[0], value[1])

    def resolve(self, n_frames: int, where: str, minimum: int = 2) -> range:
        """The frames as a ``range`` of a sequence with ``n_frames``, at least ``minimum`` of them.

        Raises :class:`InputError` naming ``where`` and the real range when the
        frames fall outside the sequence.
        """
        stop = n_frames if self.stop is None else self.stop
        if stop > n_frames or self.start >= n_frames:
            raise InputError(f"{where}: frames {self} ask for frames outside the {n_frames} there are "
                             f"(frames 0:{n_frames})")
        if stop - self.start < minimum:
            raise InputError(f"{where}: frames {self} hold {stop - self.start} frame"
                             f"{'' if stop - self.start == 1 else 's'}; at least {minimum} needed")
        return range(self.start, stop)
