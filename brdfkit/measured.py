"""Measured BRDFs: writing any Mitsuba BSDF as a MERL binary file (the ``merl`` plugin
reads it back).

:func:`write_merl` tabulates a BSDF at the format's bin centres (half/difference angles,
:mod:`mitsuba_plugins._merl`): it makes test data from the analytic models (no measured
data ship with brdfkit or any package it can install) and lets a user compare a model
with its own tabulation.  Bins where wi or wo would lie below the surface are written as
"not measured" (negative), as the database leaves them.

>>> import brdfkit, os, tempfile
>>> _ = brdfkit.set_variant("llvm_ad_rgb")
>>> path = os.path.join(tempfile.mkdtemp(), "lambert.binary")
>>> write_merl({"type": "lambert", "reflectance": 0.5}, path)["measured"] > 0.5
True
>>> import mitsuba as mi
>>> merl = mi.load_dict({"type": "merl", "filename": path})
>>> round(float(merl.lookup(mi.Vector3f(0, 0, 1), mi.Vector3f(0.6, 0, 0.8))[0][0]) * 3.14159, 3)
0.5
"""

import os

import numpy as np

from mitsuba_plugins import _merl

from .errors import ParameterError
from .io import atomic_write_bytes
from .validate import query


def tabulate(bsdf):
    """The MERL table of ``bsdf`` (a loaded BSDF, a ``mi.load_dict`` dict or a material
    name): (3, 90, 90, 180) BRDF values f = eval / cos(theta_o) at the bin centres, NaN
    where wi or wo is below the surface.  A JIT variant; the RGB channels of an RGB
    variant (a spectral variant's first three wavelengths are not RGB: refused)."""
    import mitsuba as mi
    from .testing import as_bsdf
    if mi.is_spectral:
        raise ParameterError("variant", mi.variant(), "an RGB variant (a MERL table is RGB)")
    b = as_bsdf(bsdf)
    th, td, pd = _merl.bin_centres()
    wi, wo = _merl.directions(th.ravel(), td.ravel(), pd.ravel())
    above = (wi[:, 2] > 0) & (wo[:, 2] > 0)
    value = np.zeros((3, wi.shape[0]))
    chunk = 1 << 20
    for a in range(0, wi.shape[0], chunk):
        sl = slice(a, a + chunk)
        v = np.atleast_2d(query.evaluate(b, wi[sl], wo[sl]))
        value[:, sl] = v[:3] if v.shape[0] >= 3 else np.repeat(v[:1], 3, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.where(above, value / np.where(above, wo[:, 2], 1.0), np.nan)
    return f.reshape(3, *_merl.SIZES)


def write_merl(bsdf, path):
    """Tabulate ``bsdf`` (:func:`tabulate`) and write it as a MERL binary at ``path``;
    returns ``{"path", "measured"}`` (the fraction of bins above the surface).  Writes
    atomically (:func:`brdfkit.io.atomic_write_bytes`), so that a killed run leaves no
    partial table."""
    path = os.fspath(path)
    if not os.path.isdir(os.path.dirname(os.path.abspath(path))):
        raise ParameterError("path", path, "a file in an existing folder")
    table = tabulate(bsdf)
    atomic_write_bytes(path, _merl.encode(table))
    return {"path": path, "measured": float(np.isfinite(table[0]).mean())}
