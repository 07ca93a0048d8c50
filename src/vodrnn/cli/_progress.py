"""Progress bars for the command line (the library reports progress through callbacks)."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator

from tqdm import tqdm

#: The progress callback convention used throughout vodrnn: ``progress(done, total)``.
ProgressCallback = Callable[[int, int], None]


@contextlib.contextmanager
def progress_bar(desc: str, unit: str = "frame") -> Iterator[ProgressCallback]:
    """Yield a ``progress(done, total)`` callback that drives a tqdm bar (shows rate, e.g. frames/s)."""
    bar = tqdm(desc=desc, unit=unit, dynamic_ncols=True, leave=True)
    try:
        def update(done: int, total: int) -> None:
            if bar.total != total:
                bar.total = total
            bar.update(done - bar.n)

        yield update
    finally:
        bar.close()
