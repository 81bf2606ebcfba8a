"""An OpenEXR file cut short is refused in one line before Mitsuba reads it.

Mitsuba reads an EXR's chunks on nanothread workers and aborts the process (exit 134)
in about half the runs when the file ends early (:mod:`brdfkit.exrfile`).  The files
here are written by Mitsuba (PIZ, DWAB) and by hand (their headers by
:func:`brdfkit.exrfile.header`, the rest here) from the OpenEXR file layout
(https://openexr.com/en/latest/OpenEXRFileLayout.html: uncompressed scan lines; tiles at
one level, mip-mapped and rip-mapped, both roundings; two parts).  Mitsuba reading each
hand-written file back to its pixels shows the writer follows the layout OpenEXR reads,
so a whole file that ``exrfile`` called damaged would be its own error.
"""

import os
import struct
import subprocess

import numpy as np
import pytest

from brdfkit import exrfile, scenes
from brdfkit.errors import ParameterError
from brdfkit.materials import Material
from brdfkit.render import read_exr, write_exr
from test_install_and_scenes import brdfkit_command


_attr, _header = exrfile.attribute, exrfile.header     # Mitsuba reading the files back
                                                      # checks these too


def _lines(img, y0, y1, x0, x1):
    """Rows y0..y1-1 of columns x0..x1-1, each row channel by channel (B, G, R)."""
    return b"".join(img[y, x0:x1, c].astype("<f4").tobytes()
                    for y in range(y0, y1) for c in (2, 1, 0))


def _sizes(n, rounding):
    """One axis's level sizes, halved until 1 (an independent form of the layout's)."""
    out = [n]
    while out[-1] > 1:
        out.append(-(-out[-1] // 2) if rounding else out[-1] // 2)
    return out


def _tiles(img, tile, mode, rounding):
    h, w, _ = img.shape
    xs, ys = _sizes(w, rounding), _sizes(h, rounding)
    if mode == 0:
        levels = [(0, 0, w, h)]
    elif mode == 1:
        n = max(len(xs), len(ys))
        xs, ys = xs + [1] * (n - len(xs)), ys + [1] * (n - len(ys))
        levels = [(k, k, xs[k], ys[k]) for k in range(n)]
    else:
        levels = [(lx, ly, xs[lx], ys[ly]) for ly in range(len(ys)) for lx in range(len(xs))]
    chunks = []
    for lx, ly, lw, lh in levels:
        level = img if (lx, ly) == (0, 0) else np.full((lh, lw, 3), 0.5, np.float32)
        for ty in range(0, lh, tile):
            for tx in range(0, lw, tile):
                data = _lines(level, ty, min(ty + tile, lh), tx, min(tx + tile, lw))
                chunks.append(struct.pack("<4ii", tx // tile, ty // tile, lx, ly, len(data))
                              + data)
    return chunks


def _file(head, chunks):
    start = len(head) + 8 * len(chunks)
    offsets, at = [], start
    for c in chunks:
        offsets.append(at)
        at += len(c)
    return head + struct.pack(f"<{len(chunks)}Q", *offsets) + b"".join(chunks)


def write_by_hand(path, img, tile=None, mode=0, rounding=0, parts=1):
    """An uncompressed EXR of ``img`` (H, W, 3): scan lines, or ``tile``-sized tiles
    with level ``mode`` 0 (one level), 1 (mip-map) or 2 (rip-map); ``parts`` > 1 makes a
    multi-part file of that many copies (scan lines only)."""
    h, w, _ = img.shape
    if parts > 1:
        heads = b"".join(_header(w, h, [_attr(b"name", b"string", f"p{i}".encode()),
                                        _attr(b"type", b"string", b"scanlineimage"),
                                        _attr(b"chunkCount", b"int", struct.pack("<i", h))])
                         for i in range(parts)) + b"\0"
        head = exrfile.MAGIC + struct.pack("<I", 2 | exrfile.MULTIPART) + heads
        start = len(head) + 8 * h * parts
        chunks = [struct.pack("<iii", p, y, 12 * w) + _lines(img, y, y + 1, 0, w)
                  for p in range(parts) for y in range(h)]
        offsets = [start + sum(len(c) for c in chunks[:i]) for i in range(len(chunks))]
        data = head + struct.pack(f"<{len(chunks)}Q", *offsets) + b"".join(chunks)
    elif tile:
        extra = [_attr(b"tiles", b"tiledesc", struct.pack("<IIB", tile, tile,
                                                        mode | rounding << 4))]
        head = exrfile.MAGIC + struct.pack("<I", 2 | exrfile.TILED) + _header(w, h, extra)
        data = _file(head, _tiles(img, tile, mode, rounding))
    else:
        head = exrfile.MAGIC + struct.pack("<I", 2) + _header(w, h)
        data = _file(head, [struct.pack("<ii", y, 12 * w) + _lines(img, y, y + 1, 0, w)
                            for y in range(h)])
    with open(path, "wb") as f:
        f.write(data)


IMG = np.random.default_rng(3).random((37, 23, 3)).astype(np.float32)

LAYOUTS = {"scanlines": {}, "tiles": {"tile": 8}, "mipmap-down": {"tile": 8, "mode": 1},
           "mipmap-up": {"tile": 8, "mode": 1, "rounding": 1},
           "ripmap-down": {"tile": 16, "mode": 2}, "ripmap-up": {"tile": 4, "mode": 2,
                                                                 "rounding": 1},
           "two-parts": {"parts": 2}}


def _cuts(path):
    """The file cut at several places, from inside the header to one byte short."""
    data = open(path, "rb").read()
    return data, sorted({3, 9, 60, len(data) // 3, len(data) // 2, len(data) - 1})


@pytest.mark.parametrize("layout", LAYOUTS)
def test_a_whole_hand_written_file_passes_and_every_cut_is_found(layout, tmp_path):
    path = str(tmp_path / "a.exr")
    write_by_hand(path, IMG, **LAYOUTS[layout])
    assert exrfile.problem(path) is None
    if layout != "two-parts":            # Mitsuba reads a multi-part file's first part
        np.testing.assert_array_equal(read_exr(path), IMG)
    data, cuts = _cuts(path)
    for cut in cuts:
        with open(path, "wb") as f:
            f.write(data[:cut])
        why = exrfile.problem(path)
        assert why and "cut short" in why, (cut, why)


@pytest.mark.parametrize("quality", [-1, 50])       # PIZ and DWAB, as Mitsuba writes them
def test_files_mitsuba_writes_pass_whole_and_are_found_cut(quality, tmp_path):
    import mitsuba as mi
    from brdfkit.threads import exr_safe
    path = str(tmp_path / "m.exr")
    with exr_safe():
        mi.Bitmap(np.random.default_rng(1).random((300, 40, 3)).astype(np.float32)).write(
            path, quality=quality)
    assert exrfile.problem(path) is None
    data, cuts = _cuts(path)
    for cut in cuts:
        with open(path, "wb") as f:
            f.write(data[:cut])
        assert "cut short" in exrfile.problem(path)


def test_a_damaged_header_or_chunk_table_is_one_line_never_an_exception(tmp_path):
    """An attribute shorter than its type, and a data window whose chunk table could not
    fit in the file (a flipped bit in its height), are named; nothing is allocated for a
    table the file cannot hold."""
    path = str(tmp_path / "h.exr")
    write_by_hand(path, IMG)
    data = open(path, "rb").read()
    i = data.index(b"dataWindow\0box2i\0") + len(b"dataWindow\0box2i\0")
    short = data[:i] + struct.pack("<i", 4) + data[i + 4:i + 8] + data[i + 20:]
    open(path, "wb").write(short)
    assert "header is damaged" in exrfile.problem(path)
    tall = bytearray(data)
    tall[i + 16:i + 20] = struct.pack("<i", 1 << 30)          # yMax
    open(path, "wb").write(bytes(tall))
    assert "does not fit in the file" in exrfile.problem(path)


def test_a_file_that_is_not_an_exr_is_named_so(tmp_path):
    path = tmp_path / "x.exr"
    path.write_bytes(b"P6\n1 1\n255\n\0\0\0")
    assert "not an OpenEXR file" in exrfile.problem(str(path))


def test_read_exr_refuses_a_cut_short_file_with_a_value_error(tmp_path):
    path = str(tmp_path / "c.exr")
    write_exr(path, IMG)
    data = open(path, "rb").read()
    open(path, "wb").write(data[:-7])
    with pytest.raises(ValueError, match="cut short"):
        read_exr(path)


def _scene_with_cut_sky(tmp_path):
    folder = tmp_path / "scenes"
    folder.mkdir()
    src = scenes.path_of("sky")
    (folder / "sky.xml").write_text(open(src).read())
    data = open(os.path.join(os.path.dirname(src), "sky.exr"), "rb").read()
    (folder / "sky.exr").write_bytes(data[:50000])
    return str(folder / "sky.xml")


def test_a_scene_whose_environment_map_is_cut_short_is_one_parameter_error(tmp_path):
    """``path_of`` (what the commands and report specs check before any work) and
    ``load`` (the library's entry) both refuse it."""
    path = _scene_with_cut_sky(tmp_path)
    for call, name in ((lambda: scenes.path_of(path), "--scene="),
                       (lambda: scenes.load(path, spp=4), "scene=")):
        with pytest.raises(ParameterError) as info:
            call()
        msg = str(info.value)
        assert "\n" not in msg and msg.startswith(name) and "sky.exr" in msg
        assert "cut short" in msg


def test_a_material_whose_texture_is_cut_short_is_one_parameter_error(tmp_path):
    tex = str(tmp_path / "t.exr")
    write_exr(tex, IMG)
    open(tex, "r+b").truncate(os.path.getsize(tex) - 20)
    m = Material("textured", {"type": "diffuse", "reflectance": {"type": "bitmap",
                                                                "filename": tex}})
    with pytest.raises(ParameterError, match=r"^material='textured'.*t\.exr.*cut short"):
        m.load()


@pytest.mark.slow
def test_the_render_command_on_a_cut_short_sky_exits_2_in_one_line(tmp_path):
    path = _scene_with_cut_sky(tmp_path)
    p = subprocess.run(brdfkit_command() + ["render", "--scene", path, "lambert", "--spp",
                                            "4", "--res", "16", "--out", "out"],
                       capture_output=True, text=True, cwd=str(tmp_path), timeout=120)
    lines = [t for t in p.stderr.splitlines() if t.strip()]
    assert p.returncode == 2, p.stderr
    assert len(lines) == 1 and lines[0].startswith("brdfkit: error: --scene="), p.stderr
    assert "sky.exr" in lines[0] and "cut short" in lines[0] and not os.path.exists(
        tmp_path / "out")


def _compression(path):
    data = open(path, "rb").read(4096)
    i = data.index(b"compression\0compression\0") + len(b"compression\0compression\0") + 4
    return data[i]


def test_write_exr_writes_rgb_uncompressed_and_mitsuba_reads_it_bit_for_bit(tmp_path):
    """brdfkit's own writer (exrfile.write_rgb): every float32 value comes back,
    infinities, NaN and negative zero included, and the file passes the check;
    ``small=True`` and other channel counts go through Mitsuba's writer (PIZ)."""
    import mitsuba as mi
    from brdfkit.threads import exr_safe
    img = (np.random.default_rng(5).random((33, 47, 3), np.float32) - 0.3) * 1e4
    img[0, 0] = (np.inf, -np.inf, np.nan)
    img[1, 1] = (-0.0, 1e-42, np.finfo(np.float32).max)
    ours, piz, grey = (str(tmp_path / n) for n in ("ours.exr", "piz.exr", "grey.exr"))
    write_exr(ours, img)
    write_exr(piz, img, small=True)
    write_exr(grey, img[..., :1])
    assert _compression(ours) == 0 and _compression(piz) == 4 and _compression(grey) == 4
    assert exrfile.problem(ours) is None
    back = read_exr(ours)
    assert back.dtype == np.float32
    assert np.array_equal(back.view(np.uint32), img.view(np.uint32))
    assert np.array_equal(read_exr(piz), back, equal_nan=True)
    with exr_safe():
        bmp = mi.Bitmap(ours)
    assert bmp.pixel_format() == mi.Bitmap.PixelFormat.RGB and tuple(bmp.size()) == (47, 33)
