"""One tqdm bar per (stage, item) for the long commands (experiment, demo)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from tqdm import tqdm

from vodrnn.experiment import StageProgress

_UNITS = {"render": "frame", "vo": "frame", "train": "epoch", "report": "step"}


@contextlib.contextmanager
def stage_bars() -> Iterator[StageProgress]:
    """Yield a ``progress(stage, item, done, total)`` callback drawing a bar per stage and item."""
    bars: dict[tuple[str, str], tqdm] = {}

    def update(stage: str, item: str, done: int, total: int) -> None:
        bar = bars.get((stage, item))
        if bar is None:
            bar = bars[(stage, item)] = tqdm(desc=f"{stage} {item}", total=total,
                                             unit=_UNITS.get(stage, "it"), dynamic_ncols=True)
        bar.update(done - bar.n)
        if done >= total:
            bar.close()

    try:
        yield update
    finally:
        for bar in bars.values():
            bar.close()
