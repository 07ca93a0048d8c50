import signal

import pytest

from vodrnn.signals import deferred, kept


def test_a_held_back_ctrl_c_is_raised_at_the_end_of_the_block():
    reached = False
    with pytest.raises(KeyboardInterrupt):
        with deferred(signal.SIGINT):
            signal.raise_signal(signal.SIGINT)
            reached = True  # not cut here
    assert reached and signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_an_exception_of_the_block_is_raised_in_place_of_the_held_back_signal():
    with pytest.raises(ValueError):
        with deferred(signal.SIGINT):
            signal.raise_signal(signal.SIGINT)
            raise ValueError("the start failed")
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_the_handler_replaced_in_the_block_is_put_back():
    def ours(signum, frame):
        raise AssertionError("not called")

    previous = signal.signal(signal.SIGTERM, ours)
    try:
        with kept(signal.SIGTERM):
            signal.signal(signal.SIGTERM, signal.SIG_IGN)  # as ray.init does with a handler of its own
        assert signal.getsignal(signal.SIGTERM) is ours
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_a_second_signal_is_not_held_back():
    reached = False
    with pytest.raises(KeyboardInterrupt):
        with deferred(signal.SIGINT):
            signal.raise_signal(signal.SIGINT)
            signal.raise_signal(signal.SIGINT)  # a start-up that hangs can still be stopped
            reached = True
    assert not reached and signal.getsignal(signal.SIGINT) is signal.default_int_handler
