"""Shared fixtures."""

import os
import signal
import threading
from collections.abc import Callable, Iterator

import numpy as np
import pytest

import rusttraj as rt


@pytest.fixture
def ballbot() -> rt.Ballbot:
    return rt.Ballbot()


@pytest.fixture
def quadrotor() -> rt.Quadrotor:
    return rt.Quadrotor()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture
def ctrl_c_inside() -> Iterator[Callable[[str], None]]:
    """`ctrl_c_inside("solve_sqp")` makes the next call of that `_core` function receive
    SIGINT 0.2 s after it has started, as a Ctrl-C during the solve would. Timing from the
    call, not from the test's start, keeps a slow set-up on a loaded machine from letting
    the signal arrive in Python code instead."""
    patch = pytest.MonkeyPatch()
    timers: list[threading.Timer] = []

    def arm(name: str) -> None:
        original = getattr(rt._core, name)

        def call_then_interrupt(*args: object, **kwargs: object) -> object:
            timers.append(threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGINT)))
            timers[-1].start()
            return original(*args, **kwargs)

        patch.setattr(rt._core, name, call_then_interrupt)

    yield arm
    for timer in timers:
        timer.cancel()
    patch.undo()
    assert len(timers) <= 1
