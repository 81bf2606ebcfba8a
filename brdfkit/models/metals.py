"""Real metals' colours: the Fresnel reflectance at normal incidence of Mitsuba's
measured conductors, as a spectrum and in linear sRGB.

F0(lambda) = ((n - 1)^2 + k^2) / ((n + 1)^2 + k^2) from Mitsuba 3's own complex
indices of refraction (``mitsuba/data/ior/<metal>.eta.spd`` and ``.k.spd``, the
files ``conductor`` reads for ``material="Au"``).  Its linear-sRGB value
:data:`F0_SRGB` is the reflectance of the metal under D65 seen by the CIE 1931
observer, integrated by Mitsuba (``mi.spectrum_list_to_srgb(..., bounded=False,
d65=True)``); tests/test_metals.py integrates it again, independently.

Why brdfkit does not let Mitsuba convert.  In RGB variants Mitsuba's conductors
turn eta and k into RGB first and evaluate Fresnel on those: gold's F0 comes out
(0.967, 0.802, 0.324), 5 % below its spectral value in red and blue.

How the presets carry it (overrides under :data:`.base.RGB_VARIANTS_KEY`, applied by
:func:`brdfkit.materials.for_variant`):

* spectral variants use the spectra themselves: ``material="Au"`` for the
  conductors, the F0 spectrum (:func:`f0_texture`) for the empirical lobes;
* RGB variants use :data:`F0_RGB`: :data:`F0_SRGB` scaled down, where a channel
  exceeds 1, to a largest channel of 1 (same chromaticity).  Gold's red is 1.021
  in linear sRGB (sRGB's red matching function is negative over the green, so a
  reflectance spectrum at most 1 can exceed 1 there), but RGB transport multiplies
  each channel at every bounce: a channel above 1 would be a gain (red light
  created in ``interreflection`` and the furnace) and the energy check rightly
  flags it.  Gold is carried 2.1 % darker, (1.000, 0.765, 0.336); copper and
  aluminium exactly.  The rough conductors keep Mitsuba's RGB eta and take the k
  per channel whose Fresnel at normal incidence is :data:`F0_RGB` (:func:`k_for`),
  so Fresnel still rises to 1 at grazing.

References: Mitsuba 3, ``src/bsdfs/conductor.cpp`` and ``resources/data/ior``;
CIE 15:2004 (1931 observer, D65); IEC 61966-2-1 (sRGB).
"""

import functools
import importlib.util
import math
import os

import numpy as np

from .base import rgb

METALS = ("Au", "Cu", "Al")

#: Linear sRGB of F0 under D65 (CIE 1931), by ``mi.spectrum_list_to_srgb`` in
#: Mitsuba 3.9.1 (tests/test_metals.py recomputes these and integrates them again).
F0_SRGB = {"Au": (1.020774, 0.781096, 0.343351),
           "Cu": (0.953699, 0.637101, 0.537480),
           "Al": (0.912269, 0.920476, 0.923347)}

#: Mitsuba's own RGB eta of each metal (its conversion in RGB variants).
ETA_RGB = {"Au": (0.143036, 0.375307, 1.44205),
           "Cu": (0.201005, 0.92375, 1.10222),
           "Al": (1.6575, 0.880405, 0.521244)}

#: The largest F0 a channel is given a k for (k is infinite at F0 = 1).
F0_CAP = 1.0 - 1e-4


def f0_rgb(metal):
    """The RGB F0 the presets carry in RGB variants: :data:`F0_SRGB`, scaled to a
    largest channel of 1 where one exceeds 1.

    >>> f0_rgb("Au")[0], round(f0_rgb("Au")[2], 4)
    (1.0, 0.3364)
    >>> f0_rgb("Cu") == F0_SRGB["Cu"]
    True
    """
    c = F0_SRGB[metal]
    top = max(c)
    return tuple(v / top for v in c) if top > 1 else c


F0_RGB = {m: f0_rgb(m) for m in METALS}


def fresnel_f0(eta, k):
    """A conductor's Fresnel reflectance at normal incidence.

    >>> round(fresnel_f0(1.5, 0.0), 4)
    0.04
    """
    return ((eta - 1) ** 2 + k ** 2) / ((eta + 1) ** 2 + k ** 2)


def k_for(eta, f0):
    """The k with :func:`fresnel_f0` (eta, k) = f0 (f0 capped at :data:`F0_CAP`).

    >>> round(fresnel_f0(0.2, k_for(0.2, 0.9)), 6)
    0.9
    """
    f0 = min(f0, F0_CAP)
    return math.sqrt(max(f0 * (eta + 1) ** 2 - (eta - 1) ** 2, 0.0) / (1 - f0))


def _ior_dir():
    """Mitsuba's IOR data folder, found without importing Mitsuba."""
    spec = importlib.util.find_spec("mitsuba")
    return os.path.join(os.path.dirname(spec.origin), "data", "ior")


def _read_spd(path):
    rows = []
    with open(path) as f:
        for line in f:
            line = line.split("#")[0].strip()
            if line:
                w, v = line.split()[:2]
                rows.append((float(w), float(v)))
    return rows


@functools.lru_cache(maxsize=None)
def f0_spectrum(metal):
    """``(wavelengths in nm, F0)``: the metal's Fresnel reflectance at normal
    incidence at the wavelengths of Mitsuba's eta data (k interpolated to them); read
    once per process."""
    eta = np.array(_read_spd(os.path.join(_ior_dir(), f"{metal}.eta.spd")))
    k = np.array(_read_spd(os.path.join(_ior_dir(), f"{metal}.k.spd")))
    wl = eta[:, 0]
    f0 = fresnel_f0(eta[:, 1], np.interp(wl, k[:, 0], k[:, 1]))
    return tuple(float(w) for w in wl), tuple(float(v) for v in f0)


def f0_texture(metal):
    """F0 as Mitsuba's ``irregular`` spectrum (for spectral variants)."""
    w, v = f0_spectrum(metal)
    return {"type": "irregular", "wavelengths": ", ".join(f"{x:.2f}" for x in w),
            "values": ", ".join(f"{x:.5f}" for x in v)}


def conductor_rgb(metal):
    """The RGB-variant overrides of a ``roughconductor`` with ``material=metal``:
    Mitsuba's RGB eta and the k giving :data:`F0_RGB` per channel."""
    eta = ETA_RGB[metal]
    k = [k_for(e, f) for e, f in zip(eta, F0_RGB[metal])]
    return {"material": None, "eta": rgb(*eta), "k": rgb(*k)}
