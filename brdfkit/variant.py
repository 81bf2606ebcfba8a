"""Choosing a Mitsuba variant: the one entry point every brdfkit command uses.

``set_variant("llvm_ad_rgb")`` (the default) finds a libLLVM that Dr.Jit can
use, sets the Mitsuba variant and registers the brdfkit plugins for it. It is
idempotent and may be called again with another variant.  The LLVM variants
are the default because Python plugins are traced into Dr.Jit kernels there and
run at the speed of Mitsuba's C++ plugins; in ``scalar_*`` variants every
sample is one Python call (about 40x slower), which is for debugging only.
"""

import os

from . import libllvm, threads
from .errors import EnvironmentProblem, ParameterError

DEFAULT_VARIANT = "llvm_ad_rgb"

#: Variants brdfkit supports and tests (polarized and mono variants are not).
SUPPORTED_VARIANTS = ("scalar_rgb", "scalar_spectral", "llvm_ad_rgb",
                      "llvm_ad_spectral", "cuda_ad_rgb", "cuda_ad_spectral")


def _check_name(name):
    import mitsuba as mi
    available = mi.variants()
    if name not in SUPPORTED_VARIANTS:
        raise ParameterError("variant", name, f"one of {', '.join(SUPPORTED_VARIANTS)}")
    if name not in available:
        raise EnvironmentProblem(
            f"variant {name!r} is not part of this Mitsuba build (it has: "
            f"{', '.join(available)})")


def set_variant(name=DEFAULT_VARIANT):
    """Set the Mitsuba variant ``name`` and register the brdfkit plugins for it.

    Parameters
    ----------
    name : str
        One of :data:`SUPPORTED_VARIANTS`; default ``"llvm_ad_rgb"``.

    Returns
    -------
    str
        The variant now active.

    Raises
    ------
    ParameterError
        ``name`` is not a supported variant.
    EnvironmentProblem
        The variant cannot run here: no usable libLLVM for ``llvm_*`` (the message
        names ``apt-get install libllvm19`` and the ``scalar_rgb`` alternative), or no
        CUDA device for ``cuda_*``.

    Examples
    --------
    >>> import brdfkit
    >>> brdfkit.set_variant("scalar_rgb")
    'scalar_rgb'
    >>> import mitsuba as mi
    >>> mi.load_dict({"type": "lambert"}).m_flags == mi.load_dict({"type": "diffuse"}).m_flags
    True
    """
    _check_name(name)
    if name.startswith("llvm_"):
        libllvm.configure()
    import drjit as dr
    import mitsuba as mi
    try:
        mi.set_variant(name)
        if not name.startswith("scalar_"):
            # Force the backend to start now, so that failures surface here.
            _ = dr.sum(dr.arange(mi.Float, 4))[0]
        if name.startswith("llvm_"):
            threads.cap()           # no more Dr.Jit threads than this process's cores
    except (ImportError, RuntimeError) as exc:
        if name.startswith("cuda_"):
            raise EnvironmentProblem(
                f"variant {name!r} needs a CUDA GPU and driver, which this machine does "
                f"not offer ({exc}). Use 'llvm_ad_rgb' on the CPU.") from None
        raise EnvironmentProblem(
            f"variant {name!r} could not start Dr.Jit's LLVM backend with "
            f"{os.environ.get(libllvm.ENV_VAR)} ({exc}). {libllvm.FIX}") from None
    import mitsuba_plugins
    mitsuba_plugins.register()
    return name


def working_variants(names=SUPPORTED_VARIANTS):
    """The variants of ``names`` that start on this machine (restores the current one)."""
    import mitsuba as mi
    current = mi.variant()
    ok = []
    for name in names:
        try:
            set_variant(name)
            ok.append(name)
        except (EnvironmentProblem, ParameterError):
            pass
    if current:
        set_variant(current) if current in SUPPORTED_VARIANTS else mi.set_variant(current)
    return ok
