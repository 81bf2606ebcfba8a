"""The files a material, a scene or a plugin file reads: part of every cache key.

A cached job (a report's, or a reference render in ``~/.cache/brdfkit``) is valid
only while everything it read is unchanged.  Its key holds the material's spec and
the scene's XML text, and, from here, the content (SHA-256) of every file those
name:

* in a ``mi.load_dict`` dict, every ``filename`` value (bitmap textures, meshes,
  environment maps, spectra), at any depth;
* in XML, every ``<string name="filename" value="..."/>`` and every ``filename``
  attribute (``<include filename="..."/>``, ``<spectrum filename="..."/>``); an
  included file is read for its own names, relative to its folder first;
* in a plugin file (:func:`plugin_modules`), the local modules it imports (a
  ``name.py`` or a package folder beside it), and theirs.

Relative names resolve as Mitsuba resolves them: against the scene file's folder
first (brdfkit puts it first in Mitsuba's file resolver), then the resolver's
folders, then the working directory.  A name that resolves to no file is recorded as
missing (Mitsuba will say so when it loads it).
"""

import ast
import os
import re

from . import exrfile
from .io import sha256_file_cached

_XML_NAMES = (re.compile(r"""<string\s+name\s*=\s*["']filename["']\s+value\s*=\s*["']"""
                         r"""([^"']+)["']"""),
              re.compile(r"""<(?:include|spectrum)\b[^>]*\bfilename\s*=\s*["']([^"']+)["']"""))


def names_in(obj):
    """The file names ``obj`` (a dict, a list, an XML text) refers to, in order."""
    out = []
    if isinstance(obj, dict):
        for key, value in obj.items():
            if key == "filename" and isinstance(value, str):
                out.append(value)
            else:
                out += names_in(value)
    elif isinstance(obj, (list, tuple)):
        for value in obj:
            out += names_in(value)
    elif isinstance(obj, str) and "<" in obj:
        for pattern in _XML_NAMES:
            out += pattern.findall(obj)
    return list(dict.fromkeys(out))


def search_dirs(scene_path=None):
    """Where a relative name resolves, in order: the scene's folder, Mitsuba's file
    resolver's folders, the working directory."""
    dirs = [os.path.dirname(os.path.abspath(scene_path))] if scene_path else []
    try:
        import mitsuba as mi
        dirs += [str(p) for p in mi.file_resolver()]
    except Exception:            # no variant set yet: the resolver is not there
        pass
    return list(dict.fromkeys(dirs + [os.getcwd()]))


def resolve(name, dirs):
    """The file ``name`` resolves to (absolute), or None."""
    if os.path.isabs(name):
        return name if os.path.isfile(name) else None
    for d in dirs:
        path = os.path.join(d, name)
        if os.path.isfile(path):
            return os.path.abspath(path)
    return None


def _walk(obj, dirs, seen, prefix=""):
    """``(name as written, path or None)`` for every file ``obj`` names, each path once,
    the files of an included XML file after it (their names prefixed ``name:``)."""
    for name in names_in(obj):
        path = resolve(name, dirs)
        if path is None:
            yield prefix + name, None
            continue
        if path in seen:
            continue
        seen.add(path)
        yield prefix + name, path
        if path.endswith(".xml"):
            try:
                with open(path, encoding="utf-8") as f:
                    text = f.read()
            except (OSError, UnicodeDecodeError):
                continue
            yield from _walk(text, [os.path.dirname(path)] + list(dirs), seen,
                             f"{prefix}{name}:")


def digest(obj, dirs):
    """``{name as written: SHA-256 of the file, or "missing"}`` for every file ``obj``
    names (XML files it includes read in turn); empty when it names none."""
    return dict(sorted((name, "missing" if path is None else sha256_file_cached(path))
                       for name, path in _walk(obj, dirs, set())))


def damaged(obj, dirs):
    """``(path, why)`` of the first file ``obj`` names that Mitsuba could not read
    whole, or None.  OpenEXR files are checked (:func:`brdfkit.exrfile.check`: Mitsuba
    aborts the process on a cut-short one instead of raising); a missing file or
    another format is left to Mitsuba, which raises a clear error for them."""
    for _, path in _walk(obj, dirs, set()):
        if path is not None and path.lower().endswith(".exr"):
            why = exrfile.check(path)
            if why:
                return path, why
    return None


def _local_module(name, folder):
    """The file or package folder of top-level module ``name`` beside a plugin."""
    top = name.split(".")[0]
    for path in (os.path.join(folder, top + ".py"), os.path.join(folder, top)):
        if os.path.isfile(path) or os.path.isfile(os.path.join(path, "__init__.py")):
            return path
    return None


def _imports(source):
    try:
        tree = ast.parse(source)
    except SyntaxError:
        return []
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.append(node.module)
        elif isinstance(node, ast.ImportFrom) and node.level:
            names += [node.module or a.name for a in node.names]
    return names


def plugin_modules(path, source):
    """``{path relative to the plugin's folder: SHA-256}`` of the local modules the
    plugin file at ``path`` imports (a module ``name.py`` or a package folder beside
    it, every ``.py`` in a package), and of those they import, as Python finds them
    with the plugin's folder first on ``sys.path``."""
    folder = os.path.dirname(os.path.abspath(path))
    out, todo, seen = {}, [source], set()
    while todo:
        text = todo.pop()
        for name in _imports(text):
            found = _local_module(name, folder)
            if found is None or found in seen:
                continue
            seen.add(found)
            files = [found] if os.path.isfile(found) else sorted(
                os.path.join(root, f) for root, _, fs in os.walk(found) for f in fs
                if f.endswith(".py"))
            for file in files:
                out[os.path.relpath(file, folder)] = sha256_file_cached(file)
                try:
                    with open(file, encoding="utf-8") as f:
                        todo.append(f.read())
                except (OSError, UnicodeDecodeError):
                    pass
    return dict(sorted(out.items()))
