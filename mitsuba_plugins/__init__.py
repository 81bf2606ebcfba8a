"""brdfkit's BSDFs for Mitsuba 3, written in Dr.Jit: Lambert, Phong, Blinn-Phong,
Oren-Nayar, and Ngan et al.'s Ward, Ashikhmin-Shirley and Cook-Torrance.

The plugins are ordinary Mitsuba citizens once registered: ``{"type": "lambert"}``
and ``<bsdf type="phong">`` load from dicts and XML, their parameters are
textures, ``mi.traverse`` exposes them, and they differentiate.

Registration is per Mitsuba variant, because a Python plugin class derives from
that variant's ``mi.BSDF``: :func:`register` (re)builds the plugin modules for
the variant the caller has set and registers them; it is idempotent.  brdfkit
users call :func:`brdfkit.set_variant` instead, which also finds a usable libLLVM.

The plugins are found by their modules: every public module of this package is one
plugin, whose ``NAME`` is its Mitsuba type and ``BSDF`` its class
(:data:`PLUGINS` lists them without importing any).  Adding a plugin is adding a
module; its shared machinery is in ``_bases`` (parameters, checks, traversal,
diffuse-plus-lobe sampling) and ``_lobes`` (the lobe objects).

>>> import mitsuba as mi
>>> mi.set_variant("scalar_rgb")
>>> import mitsuba_plugins
>>> mitsuba_plugins.register()[:4]
['lambert', 'phong', 'blinnphong', 'orennayar']
>>> bsdf = mi.load_dict({"type": "lambert", "reflectance": 0.25})
>>> float(bsdf.eval_diffuse_reflectance(mi.SurfaceInteraction3f())[0])
0.25
"""

import importlib
import pkgutil

from ._common import EnergyWarning, PluginParameterError

__all__ = ["EnergyWarning", "PluginParameterError", "PLUGINS", "plugin_class", "register"]


def _plugin_modules():
    """The package's public modules, in the order the plugins are listed."""
    found = sorted(m.name for m in pkgutil.iter_modules(__path__)
                   if not m.name.startswith("_"))
    first = ["lambert", "phong", "blinnphong", "orennayar"]      # the original four
    return [n for n in first if n in found] + [n for n in found if n not in first]


#: The plugin names (each its module's name and ``NAME``).
PLUGINS = tuple(_plugin_modules())

_registered = set()


def plugin_class(name):
    """The plugin class ``name`` built for the current Mitsuba variant."""
    import mitsuba as mi
    if name not in PLUGINS:
        raise KeyError(f"{name!r} is not a brdfkit plugin; they are {', '.join(PLUGINS)}")
    module = importlib.import_module(f"{__name__}.{name}")
    if module.VARIANT != mi.variant():
        module = importlib.reload(module)
    if module.NAME != name:
        raise RuntimeError(f"mitsuba_plugins.{name} declares NAME = {module.NAME!r}: a plugin "
                           f"module's NAME is its own name")
    return module.BSDF


def register():
    """Register the plugins of :data:`PLUGINS` for the current Mitsuba variant.

    Returns the list of plugin names. Calling it again for the same variant does
    nothing; calling it after switching variant registers them for that one too.
    """
    import mitsuba as mi
    variant = mi.variant()
    if variant is None:
        raise RuntimeError("mitsuba_plugins.register(): set a Mitsuba variant first "
                           "(mi.set_variant(...) or brdfkit.set_variant(...))")
    if variant not in _registered:
        for name in PLUGINS:
            mi.register_bsdf(name, plugin_class(name))
        _registered.add(variant)
    return list(PLUGINS)
