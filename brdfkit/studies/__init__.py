"""Studies: the questions users bring to brdfkit.

* :mod:`.convergence`: speed against accuracy: time to a noise target per material
  and sampling strategy, bias floors against an exact reference, crossovers;
* :mod:`.stability`: where methods fail (non-finite, energy gain, sampling
  rejected, variance blow-up) over exponent, roughness, incident angle, variant;
* :mod:`.fit`: an empirical model (normalised Phong by default) fitted to a physical
  reference by Dr.Jit AD, in BRDF space or in image space (differentiable rendering);
* :mod:`.select`: the least model each scene needs within a colour tolerance, per
  reference and scene, by time to a noise target;
* :mod:`.measured`: every model fitted to measured materials (MERL files), ranked
  per material and by median rank (Ngan et al. 2005), and their image errors;
* :mod:`.cost`: what a rendering costs (seconds per sample, time to error, bias,
  crossover), shared by convergence and select.

Every study module has the same small interface:

* ``Config``: a dataclass (:class:`.base.StudyConfig`) of the study's typed settings
  with defaults; ``Config(...).check(prefix)`` raises
  :class:`~brdfkit.errors.ParameterError` naming the parameter for a bad value, and
  ``Config.from_settings(settings, materials, seed)`` builds the configuration a report
  runs from its spec's table ``[studies.NAME]``, filling what the table leaves out
  from the report's materials;
* ``run(config)``: the study; returns a JSON-able dict;
* ``figures(data, out)``: its plots, written into ``out``; returns ``{name: relative
  path}``;
* ``summary(data)``: lines for the terminal;
* ``failures(data)`` (``fit`` only): what the study found failed, one line each;
* ``JIT_ONLY = True`` where the study cannot run in a ``scalar_*`` variant (the
  command refuses one before any work);
* optionally ``parts(config)``, ``run_part(config, part)`` and ``merge(config,
  results)`` (``stability``): the study in independent parts, which a report runs as
  parallel jobs (``run`` is then ``merge`` of every ``run_part``).

The command line (``brdfkit study NAME``) builds a ``Config`` from its arguments;
a report job builds it with ``from_settings``.  A study's HTML section belongs to the
report (:mod:`brdfkit.report.study_pages`): no study imports :mod:`brdfkit.report`.
:data:`MODULES` maps each of :data:`NAMES` to its module (imported on first use).
"""

import importlib
from collections.abc import Mapping

NAMES = ("convergence", "stability", "fit", "select", "measured")


def module(name):
    """The study module called ``name`` (one of :data:`NAMES`)."""
    if name not in NAMES:
        raise KeyError(name)
    return importlib.import_module(f"{__name__}.{name}")


class _Modules(Mapping):
    """``{name: module}`` over :data:`NAMES`, each module imported on first use."""

    def __getitem__(self, name):
        return module(name)

    def __iter__(self):
        return iter(NAMES)

    def __len__(self):
        return len(NAMES)


#: ``{name: study module}``
MODULES = _Modules()
