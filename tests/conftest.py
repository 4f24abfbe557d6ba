"""Shared pytest fixtures. Every test gets a seeded numpy Generator (`rng`) so failures are
reproducible; tests that need another seed make their own."""

import os
import signal

import numpy as np
import pytest

# Headless plotting everywhere (CI has no display).
os.environ.setdefault("MPLBACKEND", "Agg")

# The Ctrl-C tests send SIGINT to this process or to a child and expect KeyboardInterrupt. A
# runner started in the background by a non-interactive shell (`cmd &` in a script) inherits
# SIGINT *ignored*; Python then installs no handler, and children inherit the ignore across
# exec. Restore Python's handler so those tests test the code, not how pytest was launched.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
