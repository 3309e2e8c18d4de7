"""Shared fixtures."""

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
