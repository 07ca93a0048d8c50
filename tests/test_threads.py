"""Thread settings chosen by the library: limited within a kernel, restored after it."""

import threading

import cv2
import numpy as np
import pytest
from threadpoolctl import threadpool_info

from vodrnn import threads
from vodrnn.errors import InputError
from vodrnn.vo.pipeline import _read_ahead


def _blas_threads():
    return [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]


def test_blas_and_opencv_limits_apply_inside_and_are_restored():
    np.ones((2, 2)) @ np.ones((2, 2))  # BLAS loaded
    blas_before, cv_before = _blas_threads(), cv2.getNumThreads()
    with threads.blas_threads(1), threads.opencv_threads(1):
        assert set(_blas_threads()) == {1}
        assert cv2.getNumThreads() == 1
    assert _blas_threads() == blas_before and cv2.getNumThreads() == cv_before
    with threads.blas_threads(0), threads.opencv_threads(0):  # 0: leave the libraries alone
        assert _blas_threads() == blas_before and cv2.getNumThreads() == cv_before


def _overlapping_blocks(block):
    """``block()`` in two threads, entered A then B and left A then B (the order that leaked)."""
    a_in, b_in, a_out = threading.Event(), threading.Event(), threading.Event()

    def first():
        with block():
            a_in.set()
            b_in.wait()
        a_out.set()

    def second():
        a_in.wait()
        with block():
            b_in.set()
            a_out.wait()

    workers = [threading.Thread(target=first), threading.Thread(target=second)]
    for t in workers:
        t.start()
    for t in workers:
        t.join()


def test_opencv_blocks_overlapping_in_two_threads_restore_the_setting():
    saved = cv2.getNumThreads()
    try:
        cv2.setNumThreads(2)
        _overlapping_blocks(lambda: threads.opencv_threads(1))
        assert cv2.getNumThreads() == 2  # was 1: the second block restored the first one's 1
    finally:
        cv2.setNumThreads(saved)


def test_a_nested_opencv_block_restores_the_outer_blocks_count():
    saved = cv2.getNumThreads()
    try:
        with threads.opencv_threads(2):
            with threads.opencv_threads(1):  # e.g. MonocularVO.step inside a caller's block
                assert cv2.getNumThreads() == 1
            assert cv2.getNumThreads() == 2  # the reference count alone left it at 1
        assert cv2.getNumThreads() == saved
    finally:
        cv2.setNumThreads(saved)


def test_configure_changes_the_defaults_and_checks_them():
    saved = threads.defaults()
    try:
        threads.configure(opencv=2)
        assert threads.defaults() == {**saved, "opencv": 2}
        with threads.opencv_threads():
            assert cv2.getNumThreads() == 2
        with pytest.raises(ValueError):
            threads.configure(blas=-1)
        with pytest.raises(ValueError):
            threads.configure(blas=1.5)
    finally:
        threads.configure(**saved)


def test_read_ahead_yields_in_order_and_raises_at_the_bad_image():
    def read(i):
        if i == 3:
            raise InputError(f"image {i}: cannot decode")
        return np.full((2, 2), i, np.uint8)

    assert [int(im[0, 0]) for im in _read_ahead(read, range(3))] == [0, 1, 2]
    got = []
    with pytest.raises(InputError, match="image 3"):
        for im in _read_ahead(read, range(5)):
            got.append(int(im[0, 0]))
    assert got == [0, 1, 2]
    assert list(_read_ahead(read, range(0))) == []
