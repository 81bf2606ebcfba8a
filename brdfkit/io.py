"""Small file helpers: atomic writes, so that no half-written file survives a crash;
files and folders created with the process's umask (0644 / 0755 under umask 022),
so that a web server or a colleague can read what brdfkit writes; content hashes
and manifests, so that a cache is verified, not trusted; and checks that an output
can be written, made before any work."""

import hashlib
import json
import math
import os
import sys
import tempfile


def umask():
    """The process's umask (read without changing it where Linux allows)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    old = os.umask(0o022)           # elsewhere: the classic read-by-setting, put back at once
    os.umask(old)
    return old


def file_mode():
    """The mode ``open()`` gives a new file: 0666 less the umask."""
    return 0o666 & ~umask()


def dir_mode():
    """The mode ``mkdir`` gives a new folder: 0777 less the umask."""
    return 0o777 & ~umask()


def make_public_dir(path):
    """``chmod`` a folder made by :func:`tempfile.mkdtemp` (0700) to :func:`dir_mode`."""
    os.chmod(path, dir_mode())
    return path


def atomic_write_bytes(path, data):
    """Write ``data`` to ``path`` through a temporary file and an atomic rename (the
    file gets :func:`file_mode`, not mkstemp's 0600)."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=os.path.basename(path))
    try:
        with os.fdopen(fd, "wb") as f:
            os.fchmod(f.fileno(), file_mode())
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_text(path, text):
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path, obj, indent=2):
    """Write ``obj`` as strict JSON (see :func:`strict`), atomically."""
    atomic_write_text(path, json.dumps(strict(obj), indent=indent, allow_nan=False,
                                       default=_jsonable) + ("\n" if indent else ""))


#: The key beside which a dict records why some of its values are null.
UNDEFINED = "_undefined"


def strict(obj):
    """``obj`` with every NaN or infinity replaced by null, so that strict JSON parsers
    (``JSON.parse``, ``jq``) read the file; a dict that held one says which and why
    under ``"_undefined"``: ``{"slope": null, "_undefined": {"slope": "NaN"}}``.
    numpy scalars and arrays become Python numbers and lists.

    >>> strict({"a": float("nan"), "b": [1.0, float("inf")], "c": 2})
    {'a': None, 'b': [1.0, None], 'c': 2, '_undefined': {'a': 'NaN', 'b': 'non-finite entries'}}
    """
    try:
        import numpy as np
    except ImportError:              # pragma: no cover
        np = None

    def why(x):
        return "NaN" if math.isnan(x) else ("+inf" if x > 0 else "-inf")

    def walk(x):
        """(converted value, reason or None)."""
        if np is not None and isinstance(x, np.ndarray):
            x = x.tolist()
        elif np is not None and isinstance(x, np.generic):
            x = x.item()
        if isinstance(x, float):
            return (x, None) if math.isfinite(x) else (None, why(x))
        if isinstance(x, dict):
            out, notes = {}, {}
            for k, v in x.items():
                out[k], note = walk(v)
                if note:
                    notes[str(k)] = note
            if notes:
                out[UNDEFINED] = {**out.get(UNDEFINED, {}), **notes} \
                    if isinstance(out.get(UNDEFINED), dict) else notes
            return out, None
        if isinstance(x, (list, tuple)):
            items = [walk(v) for v in x]
            return [v for v, _ in items], ("non-finite entries" if any(n for _, n in items)
                                           else None)
        return x, None

    return walk(obj)[0]


def _jsonable(x):
    try:
        import numpy as np
        if isinstance(x, np.generic):
            return x.item()
        if isinstance(x, np.ndarray):
            return x.tolist()
    except ImportError:
        pass
    return str(x)


class atomic_path:
    """Context manager: yields a temporary path next to ``path``; on success the file
    written there is renamed onto ``path``, on failure it is removed.

    For writers that take a file name (``mi.Bitmap.write``, ``fig.savefig``).
    """

    def __init__(self, path):
        self.path = os.fspath(path)
        root, ext = os.path.splitext(os.path.basename(self.path))
        folder = os.path.dirname(os.path.abspath(self.path))
        os.makedirs(folder, exist_ok=True)
        self.tmp = os.path.join(folder, f".tmp-{os.getpid()}-{root}{ext}")

    def __enter__(self):
        return self.tmp

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            os.chmod(self.tmp, file_mode())
            os.replace(self.tmp, self.path)
        elif os.path.exists(self.tmp):
            os.unlink(self.tmp)
        return False


def warn(message):
    """One plain line on stderr: ``brdfkit: warning: message``."""
    print(f"brdfkit: warning: {message}", file=sys.stderr, flush=True)


# -- content hashes and manifests ------------------------------------------------------

MANIFEST = "manifest.json"


def sha256_file(path, chunk=1 << 20):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(chunk), b""):
            h.update(block)
    return h.hexdigest()


_DIGESTS = {}


def sha256_file_cached(path):
    """:func:`sha256_file`, read once per (path, size, mtime) in this process: for cache
    keys, which ask for the same inputs (a 33 MB measured table) many times.  A cached
    job's own files are verified with :func:`sha256_file`, read each time."""
    st = os.stat(path)
    key = (path, st.st_size, st.st_mtime_ns)
    if key not in _DIGESTS:
        _DIGESTS[key] = sha256_file(path)
    return _DIGESTS[key]


#: The file kinds whose content makes brdfkit's results: its code, scenes, templates.
CODE_SUFFIXES = (".py", ".xml", ".toml", ".html")
_CODE_DIGEST = []


def code_digest():
    """SHA-256 (16 hex digits) of the installed brdfkit and mitsuba_plugins packages'
    code and data (:data:`CODE_SUFFIXES`, by relative path): part of every cache key, so
    that a result computed by other code (an upgrade, an edit) is never reused (the
    version number alone does not change with every edit).  Computed once per process."""
    if not _CODE_DIGEST:
        import importlib.util
        h = hashlib.sha256()
        # the packages' folders found without importing them (no import cycle)
        roots = (os.path.dirname(os.path.abspath(__file__)),
                 os.path.dirname(importlib.util.find_spec("mitsuba_plugins").origin))
        for root in roots:
            for d, dirs, files in sorted(os.walk(root)):
                dirs[:] = sorted(x for x in dirs if x != "__pycache__")
                for f in sorted(files):
                    if f.endswith(CODE_SUFFIXES):
                        path = os.path.join(d, f)
                        h.update(os.path.relpath(path, os.path.dirname(root)).encode())
                        with open(path, "rb") as fh:
                            h.update(hashlib.sha256(fh.read()).digest())
        _CODE_DIGEST.append(h.hexdigest()[:16])
    return _CODE_DIGEST[0]


def file_record(path):
    """``{"size", "sha256"}`` of a file."""
    return {"size": os.path.getsize(path), "sha256": sha256_file(path)}


def write_manifest(folder, exclude=()):
    """Write ``folder/manifest.json`` listing every other file in ``folder`` (relative
    path, size, SHA-256); written last and atomically, so that its presence says the
    folder is complete."""
    files = {}
    for root, dirs, names in os.walk(folder):
        dirs.sort()
        for name in sorted(names):
            full = os.path.join(root, name)
            rel = os.path.relpath(full, folder).replace(os.sep, "/")
            if rel == MANIFEST or rel in exclude or name.startswith(".tmp-"):
                continue
            files[rel] = file_record(full)
    atomic_write_json(os.path.join(folder, MANIFEST), {"version": 1, "files": files})
    return files


def verify_manifest(folder, required=()):
    """``None`` when ``folder/manifest.json`` exists and every file it lists (and
    every path in ``required``) has its recorded size and SHA-256; otherwise a
    one-line reason naming the first file that does not match."""
    path = os.path.join(folder, MANIFEST)
    if not os.path.isfile(path):
        return f"{path}: missing (an unfinished folder, or one written before manifests)"
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
        files = doc["files"]
        if not isinstance(files, dict):
            raise TypeError("files is not a table")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        return f"{path}: unreadable ({type(exc).__name__}: {exc})"
    for rel in required:
        if rel not in files:
            return f"{os.path.join(folder, rel)}: not in the manifest"
    for rel, rec in files.items():
        full = os.path.join(folder, rel)
        try:
            if not os.path.isfile(full):
                return f"{full}: missing"
            size = os.path.getsize(full)
            if size != rec["size"]:
                return f"{full}: {size} bytes, the manifest says {rec['size']}"
            if sha256_file(full) != rec["sha256"]:
                return f"{full}: content changed (SHA-256 differs from the manifest)"
        except (OSError, KeyError, TypeError) as exc:
            return f"{full}: unreadable ({type(exc).__name__}: {exc})"
    return None


# -- outputs checked before any work ------------------------------------------------------

def _probe_dir(folder, param, value):
    """Raise ParameterError unless a file can be created in ``folder``, or, where it does
    not exist yet, in its nearest existing ancestor (which must be a folder).  Creates
    nothing that outlives the check."""
    from .errors import ParameterError
    probe = os.path.abspath(folder)
    while not os.path.exists(probe):
        parent = os.path.dirname(probe)
        if parent == probe:
            break
        probe = parent
    if not os.path.isdir(probe):
        raise ParameterError(param, value, f"a path brdfkit can create ({probe} is a file, "
                                           f"not a folder)")
    try:
        fd, tmp = tempfile.mkstemp(dir=probe, prefix=".tmp-probe-")
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise ParameterError(param, value, f"a path brdfkit can write to ({exc.strerror or exc}"
                                           f": {exc.filename or probe})") from None


def check_output_dir(path, param="--out"):
    """Raise ParameterError (before any work) unless ``path`` is, or can be made, a
    writable folder (nothing is created)."""
    from .errors import ParameterError
    path = os.fspath(path)
    if os.path.exists(path) and not os.path.isdir(path):
        raise ParameterError(param, path, "a folder (this is an existing file)")
    _probe_dir(path, param, path)
    return path


def check_output_file(path, param="--json"):
    """Raise ParameterError (before any work) unless a file can be written at ``path``:
    not a folder, its folder writable or creatable (nothing is created)."""
    from .errors import ParameterError
    path = os.fspath(path)
    if path.endswith(("/", os.sep)) or os.path.isdir(path):
        raise ParameterError(param, path, "a file path (this is a folder)")
    if os.path.exists(path) and not os.access(path, os.W_OK):
        raise ParameterError(param, path, "a file brdfkit can write (permission denied)")
    _probe_dir(os.path.dirname(os.path.abspath(path)), param, path)
    return path
