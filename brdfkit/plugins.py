"""Users' own plugin files: Python files run after the variant is set, e.g. to call
``mi.register_bsdf("my_bsdf", MyBSDF)``.

A plugin file is named on the command line (``--import FILE.py``, repeatable, on
every command that loads materials) or in a report spec (``plugins = [...]``,
paths relative to the spec file).  :func:`plugin_record` reads one into a plain
dict (name, absolute path, SHA-256 and source text, and the SHA-256 of every local
module it imports, :func:`brdfkit.inputs.plugin_modules`), which report jobs carry,
so that a changed file or module changes their hashes and a worker anywhere (a local
process, a Dask worker) runs exactly the text that was hashed.  A plugin runs with
its folder first on ``sys.path``, as Python runs a script.  :func:`ensure_imported`
runs each record once per process and variant.
"""

import hashlib
import os
import sys

from .errors import ParameterError
from .inputs import plugin_modules

#: ``__name__`` a plugin file runs under (so ``if __name__ == "__main__"`` blocks stay off).
RUN_NAME = "__brdfkit_import__"

_done = set()


def plugin_record(path, base_dir=None, param="--import"):
    """``{"name", "path", "sha256", "source"}`` for the Python file ``path``
    (relative paths are relative to ``base_dir``, default the working directory)."""
    text = os.fspath(path)
    full = text if os.path.isabs(text) or base_dir is None else os.path.join(base_dir, text)
    if not os.path.isfile(full):
        where = f" (relative to {base_dir})" if base_dir and not os.path.isabs(text) else ""
        raise ParameterError(param, text, f"an existing Python file{where}")
    with open(full, "rb") as f:
        raw = f.read()
    try:
        source = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError(param, text, f"a UTF-8 Python file ({exc})") from None
    rec = {"name": os.path.basename(full), "path": os.path.abspath(full),
           "sha256": hashlib.sha256(raw).hexdigest(), "source": source}
    modules = plugin_modules(full, source)
    if modules:       # the local modules it imports: an edited one changes the record
        rec["modules"] = modules
    return rec


#: ``(variant, BSDF name)`` of every name users' plugin files registered in this process.
_registered = set()


def _taken(name):
    """Whose plugin ``name`` already is in this variant (brdfkit's or Mitsuba's), or None
    when it is free."""
    import mitsuba as mi
    import mitsuba_plugins
    if name in mitsuba_plugins.PLUGINS:
        return "brdfkit's own plugin"
    try:
        mi.load_dict({"type": name})
    except Exception as exc:            # loads only with parameters: it exists all the same
        if "not found" in str(exc):
            return None
    return "a Mitsuba plugin"


def run_record(record, param="--import"):
    """Run one plugin file's source now (in the current variant).

    A bad plugin is a :class:`ParameterError` naming the file: one that raises, one that
    exits (``sys.exit``), and one that registers a BSDF under a name already taken
    (``phong``, ``diffuse``: it would silently replace brdfkit's plugin, or be ignored in
    favour of Mitsuba's); a name that a plugin file registered may be registered again."""
    import mitsuba as mi
    path = record["path"]
    namespace = {"__name__": RUN_NAME, "__file__": path, "__builtins__": __builtins__}
    register = mi.register_bsdf

    def checked_register(name, constructor):
        # a name a plugin file registered here before may be registered again (the
        # same file edited, or run again from a test's folder): it is no one else's
        clash = None if (mi.variant(), name) in _registered else _taken(name)
        if clash:
            raise ParameterError(param, path, f"a file that registers BSDFs under new names "
                                              f"({name!r} is already {clash}; rename it)")
        register(name, constructor)
        _registered.add((mi.variant(), name))

    mi.register_bsdf = checked_register
    # As Python runs a script: its folder first on sys.path, so that it imports the
    # modules beside it (whose contents are in the record's ``modules``).
    folder = os.path.dirname(path)
    if folder not in sys.path:
        sys.path.insert(0, folder)
    try:
        exec(compile(record["source"], path, "exec"), namespace)
    except ParameterError:
        raise
    except SystemExit as exc:
        raise ParameterError(param, path, f"a file that runs without exiting (it called "
                                          f"sys.exit({exc.code!r}))") from None
    except Exception as exc:
        raise ParameterError(param, path,
                             f"a file that runs without error (it raised "
                             f"{type(exc).__name__}: {exc})") from None
    finally:
        mi.register_bsdf = register


def ensure_imported(records, param="--import"):
    """Run every record not yet run in this process for the current variant (and
    this content).  Returns the names run now."""
    import mitsuba as mi
    ran = []
    for rec in records or ():
        key = (mi.variant(), rec["path"], rec["sha256"])
        if key not in _done:
            run_record(rec, param)
            _done.add(key)
            ran.append(rec["name"])
    return ran


def ensure_variant(variant, records=(), param="plugins"):
    """Set ``variant`` unless it is set, then run the user's plugin files (records of
    :func:`plugin_record`) not yet run in this process and variant."""
    import mitsuba as mi

    from .variant import set_variant
    if mi.variant() != variant:
        set_variant(variant)
    ensure_imported(records, param=param)


def registered_names():
    """The BSDF names users' plugin files registered in this process (any variant)."""
    return {name for _, name in _registered}


def import_plugin_file(path, param="--import"):
    """Read and run a user's Python file (after the variant is set); returns its record."""
    rec = plugin_record(path, param=param)
    ensure_imported([rec], param)
    return rec
