"""Lane indices divided by a count the compiled kernel does not see.

A kernel that splits its lanes into groups (a pixel's samples, a region's directions)
finds a lane's group by dividing its index by the group's size.  Written ``idx //
count`` with a Python ``count``, the count is a literal of the kernel: every new count
compiles the same kernel again (the validator's sampling check compiled its 600-op
sampling kernel once for its 2^16-sample stage and again for its 10^6 samples, about
0.1 s each time on the standard machine).  With an opaque divisor (``idx //
dr.opaque(mi.UInt32, count)``) there is one kernel, but x86 has no vector integer
division: LLVM divides lane by lane, about 2 ns per lane here.

:func:`divide` divides by multiplying with an opaque reciprocal instead (Granlund and
Montgomery's division by invariant integers, 1994, as in libdivide): one kernel for
every count, a doubling, a high multiply and a shift per lane, and the same quotient
as ``//``.

Importing this module does not import Dr.Jit (the renderer's modules load before a
variant is chosen).
"""

#: Indices :func:`divide` divides by its reciprocal: below 2^31.
LIMIT = 1 << 31


def reciprocal(count):
    """``(multiplier, shift)`` with ``floor(x / count) == (x * 2 * multiplier) >> (32 +
    shift)`` for every integer ``0 <= x < 2^31``; ``count`` from 1 to 2^31.

    With ``shift = ceil(log2 count)`` and ``multiplier = ceil(2^(31 + shift) /
    count)`` (below 2^32), the product is ``x / count`` plus ``x e / (count 2^(31 +
    shift))``, where ``e = multiplier count - 2^(31 + shift)`` lies in [0, count):
    less than ``1 / count``, which never carries the quotient past the next integer.

    >>> reciprocal(1), reciprocal(64), reciprocal(100000)
    ((2147483648, 0), (2147483648, 6), (2814749768, 17))
    >>> m, s = reciprocal(100000)
    >>> all((x * 2 * m) >> (32 + s) == x // 100000 for x in (0, 99999, 100000, 2**31 - 1))
    True
    """
    count = int(count)
    if not 1 <= count <= LIMIT:
        raise ValueError(f"count must be in [1, 2^31], got {count}")
    shift = (count - 1).bit_length()
    return -(-(1 << (31 + shift)) // count), shift


def divide(x, count, bound=LIMIT):
    """``x // count`` for an unsigned 32-bit Dr.Jit array ``x`` and a Python int
    ``count``, with ``count`` opaque: every count runs the same kernel.  ``bound``
    (exclusive) bounds ``x``'s lanes (the caller's promise: a lane index of a launch
    of ``bound`` lanes); with a bound above 2^31 this is Dr.Jit's own ``//`` by the
    opaque count (lane by lane, and exact too).

    >>> import drjit as dr, mitsuba as mi
    >>> mi.set_variant("llvm_ad_rgb")
    >>> idx = dr.arange(mi.UInt32, 12)
    >>> divide(idx, 5)
    [0, 0, 0, 0, 0, 1, 1, 1, 1, 1, 2, 2]
    """
    import drjit as dr
    t = type(x)
    if bound > LIMIT:
        return x // dr.opaque(t, count)
    multiplier, shift = reciprocal(count)
    return dr.mul_hi(x + x, dr.opaque(t, multiplier)) >> dr.opaque(t, shift)
