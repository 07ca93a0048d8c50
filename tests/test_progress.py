import io

import numpy as np

from vodrnn.cli._progress import progress_bar
from vodrnn.cli._stages import stage_bars


class Terminal(io.StringIO):
    def isatty(self):
        return True


def run_stages(stream):
    with stage_bars(stream) as progress:
        for seq in ("00", "07"):
            for done in range(1, 51):
                progress("vo", seq, done, 50)
        for epoch in range(1, 1095):
            progress("train", "drnn", epoch, 1500)
        progress("train", "drnn", 1094, 1500, message="converged: mu above 1e10 at epoch 1094")
        progress("train", "drnn", 1094, 1500)  # a late report from the worker: ignored
        progress("report", "figures", 0, 1)
        progress("report", "figures", 1, 1)


def test_redirected_output_is_plain_lines_per_item():
    out = io.StringIO()
    run_stages(out)
    text = out.getvalue()
    assert "\r" not in text and "\x1b" not in text
    lines = text.splitlines()
    assert [line.split(":")[0] for line in lines] == ["vo 00", "vo 00", "vo 07", "vo 07", "train drnn",
                                                      "train drnn", "report figures", "report figures"]
    assert lines[0] == "vo 00: started, 50 frames"
    assert lines[1].startswith("vo 00: done 50/50 frames in ")
    assert lines[5].startswith("train drnn: stopped at 1094/1500 epochs in ")
    assert lines[5].endswith(": converged: mu above 1e10 at epoch 1094")


def test_terminal_bar_ends_with_the_reason_not_a_frozen_percentage():
    out = Terminal()
    with progress_bar("train drnn", unit="epoch", stream=out) as progress:
        for epoch in range(1, 1095):
            progress(epoch, 1500)
        progress(1094, 1500, message="converged: mu above 1e10 at epoch 1094")
    last = out.getvalue().split("\r")[-1]
    assert "converged: mu above 1e10 at epoch 1094" in last and "1094/1094" in last and "73%" not in last


def test_nothing_is_printed_before_the_first_report():
    for stream in (io.StringIO(), Terminal()):
        try:
            with progress_bar("vo", stream=stream), stage_bars(stream):
                raise ValueError("bad input")
        except ValueError:
            pass
        assert stream.getvalue() == ""


def test_plain_line_gives_the_rate_of_a_long_item(monkeypatch):
    clock = iter([100.0, 105.0, 112.5])  # start, the check after frame 1 (no line: < 30 s), the end
    monkeypatch.setattr("vodrnn.cli._progress.time.monotonic", lambda: next(clock))
    out = io.StringIO()
    with progress_bar("vo 00", stream=out) as progress:
        progress(1, 50)
        progress(50, 50)
    assert out.getvalue().splitlines()[1] == "vo 00: done 50/50 frames in 12.5 s (4.0 frame/s)"


def test_an_interrupted_item_says_where_it_stopped():
    out = io.StringIO()
    try:
        with progress_bar("vo 00", stream=out) as progress:
            progress(3, 10)
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        pass
    lines = out.getvalue().splitlines()
    assert len(lines) == 2 and lines[1].startswith("vo 00: stopped at 3/10 frames in ")


def test_redirected_output_says_how_far_a_long_item_is(monkeypatch):
    from vodrnn.cli import _progress

    clock = iter(range(0, 10_000, 7))  # each reading of the clock: 7 s later
    monkeypatch.setattr(_progress.time, "monotonic", lambda: float(next(clock)))
    out = io.StringIO()
    with progress_bar("synth 07", stream=out) as progress:
        for done in range(1, 21):
            progress(done, 20)
    lines = out.getvalue().splitlines()
    assert lines[0] == "synth 07: started, 20 frames" and lines[-1].startswith("synth 07: done 20/20 frames")
    middle = lines[1:-1]
    assert 3 <= len(middle) <= 10 and all(" frames in " in line and "(7.0 s/frame)" in line for line in middle)


def test_a_slow_item_says_its_time_each_and_an_affine_fit_is_timed_from_its_start(monkeypatch):
    clock = iter([100.0, 100.1, 122.6])  # start, the check after the first report, the end: 22.6 s
    monkeypatch.setattr("vodrnn.cli._progress.time.monotonic", lambda: next(clock))
    out = io.StringIO()
    with progress_bar("report figures", unit="step", stream=out) as progress:
        progress(0, 1)
        progress(1, 1)
    assert out.getvalue().splitlines()[1] == "report figures: done 1/1 step in 22.6 s (22.6 s/step)"  # not 0.0 step/s

    from vodrnn.drnn.correctors import make_corrector

    rng = np.random.default_rng(0)
    X = rng.normal(size=(200, 3)) * 0.01
    calls: list[tuple[int, int]] = []
    make_corrector("affine").fit(X, X * 1.01, progress=lambda d, t: calls.append((d, t)))
    assert calls == [(0, 1), (1, 1)]  # a start, so that its line times the fit ("done 1/1 in 0.0 s" before)


def test_stage_progress_of_four_arguments_is_never_given_a_message():
    from vodrnn.experiment import _stage
    from vodrnn.run.cache import takes_message

    seen: list[tuple] = []

    def four(stage, item, done, total):  # a caller's callback from before progress had messages
        seen.append((stage, item, done, total))

    def five(stage, item, done, total, message=None):
        seen.append((stage, item, done, total, message))

    assert not takes_message(four, 5) and takes_message(five, 5) and takes_message(lambda *a: None, 5)
    old, new = _stage(four, "train"), _stage(five, "train")
    assert not takes_message(old, 4) and takes_message(new, 4)  # so the training tells the notice instead
    old("drnn", 3, 10)
    new("drnn", 3, 10, "stopped")
    assert seen == [("train", "drnn", 3, 10), ("train", "drnn", 3, 10, "stopped")]


def test_a_long_item_that_has_done_nothing_yet_says_so_without_a_rate(monkeypatch):
    clock = iter([0.0, 31.0, 40.0, 62.0])  # start, the checks of two reports (a line at 31 s), the end
    monkeypatch.setattr("vodrnn.cli._progress.time.monotonic", lambda: next(clock))
    out = io.StringIO()
    with progress_bar("train affine", unit="epoch", stream=out) as progress:
        progress(0, 1)
        progress(0, 1)
        progress(1, 1)
    assert out.getvalue().splitlines()[1] == "train affine: 0/1 epoch in 31 s"  # it divided by zero
