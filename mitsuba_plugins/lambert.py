"""Lambertian reflection, ``type="lambert"``.

f(wi, wo) = R / pi for wi and wo above the surface, 0 otherwise (one-sided,
like Mitsuba's ``diffuse``).  Sampling draws wo from the cosine-weighted
hemisphere with the same warp as ``diffuse``
(:func:`mitsuba.warp.square_to_cosine_hemisphere`), so that at the same seed the
two render the same image to float precision.

Parameters
----------
reflectance : float, rgb or texture, default 0.5
    The albedo R, finite and >= 0 in every channel.  Values above 1 create energy:
    allowed, as in ``diffuse``, for studies, with an
    :class:`~mitsuba_plugins.EnergyWarning` (printed once per distinct message).
sampling : {'cosine', 'uniform'}, default 'cosine'
    ``uniform`` samples the hemisphere uniformly (pdf 1/(2 pi)), for convergence
    studies; it renders the same image in expectation with more noise.  Fixed at
    load time: ``mi.traverse`` shows it as a read-only integer code (the index in
    :data:`SAMPLINGS`), the property ``.sampling`` and ``str(bsdf)`` by name.

A reflectance set through ``mi.traverse`` is checked by ``params.update()`` with
the load-time rule; a bad one raises and the previous texture values are put back.

References
----------
J. H. Lambert, *Photometria*, 1760.  Mitsuba 3, ``src/bsdfs/diffuse.cpp``.
"""

import mitsuba as mi

from ._bases import hemisphere_base

NAME = "lambert"
VARIANT = mi.variant()

SAMPLINGS = ("cosine", "uniform")


class Lambert(hemisphere_base()):
    """Lambertian BSDF with a textured ``reflectance``; see the module docstring."""

    _PLUGIN = NAME
    _CHOICES = {"sampling": (SAMPLINGS, "cosine")}

    def _energy(self, values):
        hi = values["reflectance"][1]
        if max(hi) > 1 + 1e-6:               # float32 rounding of 1 is fine
            return [f"reflectance reaches {max(hi):.6g} > 1 in some channel: the BSDF "
                    f"then reflects more energy than it receives"]
        return []


BSDF = Lambert
