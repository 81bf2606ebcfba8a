"""A measured BRDF in the MERL database's binary format (brdfkit's ``merl`` plugin):
a reference, never a candidate (no fit, no presets: the data are not shipped).

The contract suite loads it from :func:`example`, a file written here from a closed
form in numpy (Lambert plus a Blinn-Phong lobe, in the format's own coordinates).

References: W. Matusik et al., "A data-driven reflectance model", SIGGRAPH 2003.
"""

import os
import tempfile

import numpy as np

from ..io import atomic_write_bytes
from .base import Model, Parameter


def example(path=None):
    """``{"type": "merl", "filename": PATH}`` of a table written once at ``path``
    (default: one file per user in the temporary folder, reused by every process: its
    content never changes): f = 0.2/pi + 0.5 C(n) cos^n(theta_h) per channel scaled by
    (1, 0.8, 0.6), n = 40, C(n) Blinn-Phong's normalisation."""
    from mitsuba_plugins import _merl
    path = path or os.path.join(tempfile.gettempdir(),
                                f"brdfkit-merl-example-{os.getuid()}-v1.binary")
    if not (os.path.isfile(path) and os.path.getsize(path) == _merl.FILE_BYTES):
        th, td, pd = _merl.bin_centres()
        n = 40.0
        c = (n + 2) * (n + 4) / (8 * np.pi * (n + 2.0 ** (-n / 2)))
        f = 0.2 / np.pi + 0.5 * c * np.cos(th) ** n
        table = np.stack([f * k for k in (1.0, 0.8, 0.6)])
        # concurrent writers each write their own temporary file of the same bytes
        atomic_write_bytes(path, _merl.encode(table))
    return {"type": "merl", "filename": path}


MODEL = Model(
    name="merl", plugin="merl", family="measured", lobe="tabulated",
    description="a measured BRDF in MERL's binary format (brdfkit plugin)",
    references="Matusik et al., SIGGRAPH 2003",
    parameters=(
        Parameter("filename", "file", "", "a MERL .binary file"),
        Parameter("sampling", "string", "cosine", "the sampling strategy",
                  choices=("cosine", "uniform", "importance")),
    ),
    strategies={"lobe": {"sampling": "importance"}, "cosine": {"sampling": "cosine"},
                "uniform": {"sampling": "uniform"}},
    example=example,
    file_extensions=(".binary",),
)
