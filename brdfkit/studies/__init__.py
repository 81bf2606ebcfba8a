"""Studies: the questions users bring to brdfkit.

* :mod:`.convergence`: speed against accuracy, per material and sampling strategy;
* :mod:`.stability`: where methods fail (non-finite, energy gain, sampling
  rejected, variance blow-up) over exponent, roughness, incident angle, variant;
* :mod:`.fit`: normalised Phong fitted to a physical reference by Dr.Jit AD;
* :mod:`.select`: the least model a scene needs within a colour tolerance.

Each study module has ``run(...)`` (library; returns a JSON-able dict),
``figures(data, out)`` (plots; returns ``{name: relative path}``), ``summary(data)``
(lines for the terminal), ``report(materials,
out_dir, seed)`` (a report job: returns ``(data, files)``) and ``html(data, out)``
(its report section).  :data:`STUDIES` and :data:`STUDY_HTML` dispatch by name.
"""

import importlib

NAMES = ("convergence", "stability", "fit", "select")


def module(name):
    return importlib.import_module(f"{__name__}.{name}")


class _Registry(dict):
    def __init__(self, attr):
        super().__init__()
        self.attr = attr
        for n in NAMES:
            self[n] = None

    def __getitem__(self, name):
        return getattr(module(name), self.attr)


#: ``{name: report(materials, out_dir, seed) -> (data, files)}``
STUDIES = _Registry("report")
#: ``{name: html(data, out) -> str}``
STUDY_HTML = _Registry("html")
