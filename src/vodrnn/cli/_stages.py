"""Progress of the long commands (experiment, demo): one bar or line pair per (stage, item)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Protocol, TextIO

from vodrnn.cli._progress import ItemProgress

_UNITS = {"render": "frame", "vo": "frame", "read": "frame", "train": "epoch", "report": "step"}


class StageCallback(Protocol):
    """``progress(stage, item, done, total, message=None)``: ``message`` ends the item with that reason."""

    def __call__(self, stage: str, item: str, done: int, total: int,
                 message: str | None = None) -> None: ...


@contextlib.contextmanager
def stage_bars(stream: TextIO | None = None) -> Iterator[StageCallback]:
    """Yield a stage-progress callback; each (stage, item) gets its own :class:`ItemProgress`.

    Output goes to ``stream`` (default ``sys.stderr``): bars on a terminal, plain lines
    elsewhere.  Reports of an item that has ended (late ones from a worker process) are ignored.
    """
    items: dict[tuple[str, str], ItemProgress] = {}

    def update(stage: str, item: str, done: int, total: int, message: str | None = None) -> None:
        current = items.get((stage, item))
        if current is None:
            current = items[(stage, item)] = ItemProgress(f"{stage} {item}", _UNITS.get(stage, "item"),
                                                          stream)
        current.update(done, total, message)

    try:
        yield update
    finally:
        for current in items.values():
            current.close()
