"""Is an OpenEXR file whole?  Checked before Mitsuba reads one.

Mitsuba reads an EXR's pixel chunks on nanothread workers.  When the file ends early
(a copy cut short, a full disk, a damaged install) OpenEXR throws ``EOFException``
there, where nothing catches it, and the process aborts (exit 134) in about half the
runs instead of raising.  :func:`problem` reads only the file's header, its chunk
offset table and each chunk's few header bytes (layout: the OpenEXR file layout
document, https://openexr.com/en/latest/OpenEXRFileLayout.html) and says what is
missing, so that brdfkit can refuse the file with one line before Mitsuba sees it.

It checks scan-line and tiled images, single- and multi-part.  Deep images and
compressions it does not know are checked as far as their header only.

:func:`write_rgb` writes an RGB image as an uncompressed scan-line float32 file, the
same layout: 0.8 ms for 128 x 128 pixels where Mitsuba's PIZ writer takes 15 ms, for
files about 1.4 times larger (a report writes some 500 such images).

>>> import os, tempfile, numpy as np
>>> from brdfkit.render import write_exr
>>> path = os.path.join(tempfile.mkdtemp(), "a.exr")
>>> write_exr(path, np.ones((40, 8, 3), np.float32))
>>> problem(path) is None
True
>>> data = open(path, "rb").read()
>>> _ = open(path, "wb").write(data[:len(data) - 10])
>>> problem(path).startswith("chunk 40 of 40 ends at byte")   # one scan line per chunk
True
"""

import os
import struct

MAGIC = b"\x76\x2f\x31\x01"
TILED, DEEP, MULTIPART = 0x200, 0x800, 0x1000

#: Scan lines per chunk of each compression (OpenEXR's ``Compression`` enum, in order).
LINES_PER_CHUNK = (1, 1, 1, 16, 32, 16, 32, 32, 32, 256)


class _Truncated(Exception):
    pass


class _Reader:
    """Sequential reads of a file that raise :class:`_Truncated` at its end."""

    def __init__(self, f):
        self.f = f

    def take(self, n):
        data = self.f.read(n)
        if len(data) < n:
            raise _Truncated
        return data

    def cstring(self):
        out = bytearray()
        while True:
            c = self.take(1)
            if c == b"\0":
                return bytes(out)
            out += c
            if len(out) > 1024:
                raise _Truncated

    def header(self):
        """``{name: (type, value bytes)}``; empty for the empty header that ends a
        multi-part file's list."""
        attrs = {}
        while True:
            name = self.cstring()
            if not name:
                return attrs
            kind = self.cstring()
            (size,) = struct.unpack("<i", self.take(4))
            if size < 0:
                raise _Truncated
            if name in (b"dataWindow", b"compression", b"tiles", b"chunkCount", b"type"):
                attrs[name] = (kind, self.take(size))
            else:
                self.f.seek(size, os.SEEK_CUR)


def _levels(n, mode, rounding, top):
    """The sizes of a tiled image's levels along an axis of ``n`` pixels, where the
    levels are counted from ``top`` pixels (the larger axis for a mip-map)."""
    if mode == 0:
        return [n]
    count = (top - 1).bit_length() if rounding else top.bit_length() - 1
    return [max((n + (1 << k) - 1) >> k if rounding else n >> k, 1) for k in range(count + 1)]


def _chunk_count(attrs, tiled):
    """How many chunks the part with header ``attrs`` has, or None where unknown."""
    if b"chunkCount" in attrs:
        return struct.unpack("<i", attrs[b"chunkCount"][1][:4])[0]
    if b"dataWindow" not in attrs:
        return None
    x0, y0, x1, y1 = struct.unpack("<4i", attrs[b"dataWindow"][1][:16])
    w, h = x1 - x0 + 1, y1 - y0 + 1
    if w < 1 or h < 1:
        return None
    if tiled:
        if b"tiles" not in attrs:
            return None
        tx, ty, mode = struct.unpack("<IIB", attrs[b"tiles"][1][:9])
        level_mode, rounding = mode & 0xF, mode >> 4
        if tx < 1 or ty < 1 or level_mode > 2:
            return None
        xs = _levels(w, level_mode, rounding, max(w, h) if level_mode == 1 else w)
        ys = _levels(h, level_mode, rounding, max(w, h) if level_mode == 1 else h)
        pairs = zip(xs, ys) if level_mode < 2 else ((a, b) for a in xs for b in ys)
        return sum(-(-a // tx) * -(-b // ty) for a, b in pairs)
    comp = attrs.get(b"compression", (None, b"\0"))[1][0]
    if comp >= len(LINES_PER_CHUNK):
        return None
    return -(-h // LINES_PER_CHUNK[comp])


def problem(path):
    """Why the OpenEXR file at ``path`` cannot be read whole (one line), or None."""
    try:
        size = os.path.getsize(path)
        with open(path, "rb") as f:
            r = _Reader(f)
            if r.take(4) != MAGIC:
                return "not an OpenEXR file (its first four bytes are not OpenEXR's)"
            flags = struct.unpack("<I", r.take(4))[0]
            multipart = bool(flags & MULTIPART)
            parts = []
            while True:
                attrs = r.header()
                if not attrs and multipart:
                    break
                parts.append(attrs)
                if not multipart:
                    break
            kinds = [a.get(b"type", (None, b""))[1].rstrip(b"\0") for a in parts]
            tiled = [b"tiledimage" in k or (not multipart and bool(flags & TILED))
                     for k in kinds]
            counts = [_chunk_count(a, t) for a, t in zip(parts, tiled)]
            if any(c is None for c in counts) or flags & DEEP or any(b"deep" in k for k in kinds):
                return None             # a layout this check does not know: Mitsuba decides
            total = sum(counts)
            if min(counts) < 0 or 8 * total > size - f.tell():
                return (f"its chunk table of {total} entries does not fit in the file's "
                        f"{size} bytes: the file is damaged or cut short")
            tables = [struct.unpack(f"<{c}Q", r.take(8 * c)) for c in counts]
            start = f.tell()
            index = 0
            for offsets, t in zip(tables, tiled):
                head = (4 if multipart else 0) + (20 if t else 8)
                for offset in offsets:
                    index += 1
                    if offset < start or offset + head > size:
                        return (f"chunk {index} of {total} starts at byte {offset}, outside the "
                                f"file's {size} bytes: the file is damaged or cut short")
                    f.seek(offset + head - 4)
                    (n,) = struct.unpack("<i", r.take(4))
                    if n < 0 or offset + head + n > size:
                        return (f"chunk {index} of {total} ends at byte {offset + head + n}, "
                                f"past the file's {size} bytes: the file is cut short")
    except _Truncated:
        return f"its header or chunk table ends early ({size} bytes): the file is cut short"
    except (struct.error, IndexError):         # an attribute shorter than its type
        return "its header is damaged (an attribute shorter than its type)"
    except OSError as exc:
        return f"unreadable ({exc.strerror or exc})"
    return None


def attribute(name, kind, data):
    """One header attribute: its name, type name, size and value bytes."""
    return name + b"\0" + kind + b"\0" + struct.pack("<i", len(data)) + data


def header(w, h, extra=()):
    """The header of a ``w`` x ``h`` uncompressed image of float32 B, G, R channels
    (every attribute the format requires, then ``extra`` attributes), with its end."""
    window = struct.pack("<4i", 0, 0, w - 1, h - 1)
    chans = b"".join(n + b"\0" + struct.pack("<iB3xii", 2, 0, 1, 1)
                     for n in (b"B", b"G", b"R")) + b"\0"
    return b"".join([attribute(b"channels", b"chlist", chans),
                     attribute(b"compression", b"compression", b"\0"),
                     attribute(b"dataWindow", b"box2i", window),
                     attribute(b"displayWindow", b"box2i", window),
                     attribute(b"lineOrder", b"lineOrder", b"\0"),
                     attribute(b"pixelAspectRatio", b"float", struct.pack("<f", 1.0)),
                     attribute(b"screenWindowCenter", b"v2f", struct.pack("<2f", 0.0, 0.0)),
                     attribute(b"screenWindowWidth", b"float", struct.pack("<f", 1.0)),
                     *extra]) + b"\0"


def write_rgb(f, image):
    """Write ``image`` (H, W, 3: R, G, B) to the open binary file ``f`` as an
    uncompressed scan-line OpenEXR image of 32-bit floats (channels B, G, R, as the
    format orders them; one line per chunk)."""
    import numpy as np
    img = np.ascontiguousarray(image, dtype="<f4")
    h, w, c = img.shape
    if c != 3 or h < 1 or w < 1:
        raise ValueError(f"write_rgb takes an (H, W, 3) image, not {img.shape}")
    head = MAGIC + struct.pack("<I", 2) + header(w, h)
    line = 12 * w
    rows = np.empty((h, 8 + line), np.uint8)
    rows[:, :8] = np.stack([np.arange(h, dtype="<i4"), np.full(h, line, "<i4")],
                           axis=1).view(np.uint8)
    rows[:, 8:] = np.ascontiguousarray(img[:, :, ::-1].transpose(0, 2, 1)).reshape(
        h, -1).view(np.uint8)
    start = len(head) + 8 * h
    offsets = start + np.arange(h, dtype="<u8") * (8 + line)
    f.write(head)
    f.write(offsets.tobytes())
    f.write(rows.tobytes())


_SEEN = {}


def check(path):
    """:func:`problem` memoised per (path, size, mtime): a file read often costs once."""
    try:
        st = os.stat(path)
        key = (os.path.abspath(path), st.st_size, st.st_mtime_ns)
    except OSError as exc:
        return f"unreadable ({exc.strerror or exc})"
    if key not in _SEEN:
        _SEEN[key] = problem(path)
    return _SEEN[key]
