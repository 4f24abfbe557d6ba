"""Shared pytest fixtures. Every test gets a seeded numpy Generator (`rng`) so failures are
reproducible; tests that need another seed make their own."""
import os

import numpy as np
import pytest

# Headless plotting everywhere (CI has no display).
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
