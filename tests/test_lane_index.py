"""brdfkit.lane_index: ``//`` by a count the kernel does not see, exactly, and the
kernels that divide with it compiled once for every count."""

import drjit as dr
import mitsuba as mi
import numpy as np
import pytest

from brdfkit import lane_index
from brdfkit.validate import query, sampling

from conftest import jit_kernels

COUNTS = [1, 2, 3, 5, 7, 63, 64, 65, 1000, 8192, 100_000, 999_983, 2 ** 20 + 1,
          2 ** 30 + 3, 2 ** 31 - 1, 2 ** 31]


def _jit_kernels(run):
    """(operation count, hash) of the JIT kernels ``run()`` launches."""
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        dr.kernel_history()                       # clear
        run()
        return jit_kernels(dr.kernel_history())
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)


@pytest.mark.parametrize("count", COUNTS)
def test_the_quotient_is_floor_division_for_every_index_below_2_31(llvm_rgb, count):
    gen = np.random.default_rng(count % 1000)
    x = np.concatenate([[0, 1, 2 ** 31 - 1, 2 ** 31 - 2],
                        np.clip([count - 1, count, count + 1, 2 * count - 1, 2 * count],
                                0, 2 ** 31 - 1),
                        gen.integers(0, 2 ** 31, 20_000)]).astype(np.uint32)
    got = np.array(lane_index.divide(query.to_jit(mi.UInt32, x), count), np.int64)
    assert np.array_equal(got, x.astype(np.int64) // count)


def test_from_2_31_lanes_on_it_is_dr_jit_s_own_division():
    x = mi.UInt32([0, 6, 2 ** 31 + 5, 2 ** 32 - 1])
    want = [0, 2, (2 ** 31 + 5) // 3, (2 ** 32 - 1) // 3]
    assert np.array_equal(np.array(lane_index.divide(x, 3, bound=2 ** 32)), want)


def test_counts_outside_its_range_are_refused():
    for bad in (0, -4, 2 ** 31 + 1):
        with pytest.raises(ValueError, match=r"count must be in \[1, 2\^31\]"):
            lane_index.reciprocal(bad)


def test_one_kernel_divides_by_every_count(llvm_rgb):
    def kernels(div):
        seen = set()
        for count in (7, 64, 1000):
            seen |= {k for _, k in _jit_kernels(
                lambda: dr.eval(div(dr.arange(mi.UInt32, 4096), count) + 1))}
        return seen
    assert len(kernels(lane_index.divide)) == 1
    assert len(kernels(lambda x, c: x // c)) == 3      # a literal count: one kernel each


def test_the_sampling_check_draws_every_sample_count_with_one_kernel(llvm_rgb):
    """Its 2^16-sample stage, its full stage and the stability screen's count run one
    kernel (a literal count compiled the 600-op kernel once per count)."""
    bsdfs = [mi.load_dict({"type": "roughconductor", "alpha": 0.3})]
    wi = query.incident([0.0, 45.0])
    which = np.zeros(len(wi), int)

    def big(samples):
        launched = _jit_kernels(lambda: sampling._draw(bsdfs, wi, which, samples, 1, True))
        top = max(ops for ops, _ in launched)
        return {k for ops, k in launched if ops >= top // 2}
    first = big(4096)
    assert first and big(5000) == first and big(1 << 13) == first
