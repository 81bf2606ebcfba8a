"""Shared fixtures.  Every test runs in ``llvm_ad_rgb`` unless it sets another variant."""

import os

import numpy as np
import pytest

import brdfkit
from brdfkit import threads

# pytest-xdist's workers share the cores as the report's do: each its share of Dr.Jit's
# threads (brdfkit.threads: nanothread's spinning threads would slow the others), and
# so does every process a test starts (a report, its workers, a command): they inherit
# the share through $BRDFKIT_CORES
if os.environ.get("PYTEST_XDIST_WORKER_COUNT"):
    _share = threads.per_worker(int(os.environ["PYTEST_XDIST_WORKER_COUNT"]))
    os.environ[threads.CORES_VAR] = str(_share)
    threads.limit(_share)


@pytest.fixture(autouse=True)
def llvm_rgb():
    """Set the default variant before each test (tests may switch it)."""
    brdfkit.set_variant("llvm_ad_rgb")
    yield


@pytest.fixture
def load():
    """Load a BSDF from a dict in the current variant."""
    import mitsuba as mi
    return lambda spec: mi.load_dict(spec)


def local_dirs(theta_deg, phi_deg=0.0):
    """Directions for polar/azimuth angles in degrees, (N, 3)."""
    t, p = np.broadcast_arrays(np.radians(theta_deg), np.radians(phi_deg))
    return np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1)


def jit_kernels(history):
    """(operation count, hash) of each JIT kernel of a Dr.Jit kernel history."""
    import drjit as dr
    return [(h.get("operation_count") or 0, str(h.get("hash")))
            for h in history if h.get("type") == dr.KernelType.JIT]


@pytest.fixture
def launched_kernels(monkeypatch):
    """A list that fills with the (operation count, hash) of every JIT kernel that
    brdfkit.render.render's passes launch (as render reads its kernel history)."""
    from brdfkit import render
    launched = []

    def record(history):
        launched.extend(jit_kernels(history))
        return 0.0
    monkeypatch.setattr(render, "_compile_ms", record)
    return launched
