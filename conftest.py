"""Collection-time setup: a Mitsuba variant must be set before the plugin modules
(imported by --doctest-modules) can define their mi.BSDF subclasses.  Without a
usable libLLVM the run stops here with the fix (exit 2), not with an LLVM abort."""

import pytest

import brdfkit


def pytest_configure(config):
    try:
        brdfkit.set_variant("llvm_ad_rgb")
    except brdfkit.EnvironmentProblem as exc:
        pytest.exit(f"brdfkit: {exc}", returncode=2)
