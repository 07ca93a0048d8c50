"""Argument types shared by several commands."""

from __future__ import annotations

from vodrnn.errors import InputError


def parse_frames(text: str) -> tuple[int, int | None]:
    """Parse ``"A:B"`` (frames A .. B-1, either side may be empty) into (A, B or None)."""
    start, sep, stop = text.partition(":")
    try:
        if not sep:
            raise ValueError
        return int(start) if start else 0, int(stop) if stop else None
    except ValueError:
        raise InputError(f"--frames {text!r}: expected A:B (frames A to B-1)") from None
