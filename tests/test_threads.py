"""Dr.Jit's threads in worker processes (brdfkit.threads): each worker of a pool that
fills the machine gets its share, and OpenEXR I/O still runs with one thread."""

import subprocess
import sys
import textwrap
import threading
import time

import pytest

from brdfkit import threads
from brdfkit.errors import ParameterError


def test_each_worker_gets_its_share_of_the_cores_and_at_least_one_thread():
    n = threads.cores()
    assert threads.per_worker(1) == n
    assert threads.per_worker(2) == max(1, n // 2)
    assert threads.per_worker(n + 1) == 1
    assert threads.per_worker(0) == n          # "no count" is one worker


def test_brdfkit_cores_bounds_every_share_and_a_bad_value_names_the_variable(monkeypatch):
    monkeypatch.delenv(threads.CORES_VAR, raising=False)
    n = threads.cores()
    monkeypatch.setenv(threads.CORES_VAR, "1")
    assert threads.cores() == 1 and threads.per_worker(1) == 1 and threads.per_worker(2) == 1
    monkeypatch.setenv(threads.CORES_VAR, str(n + 5))     # never more than it may run on
    assert threads.cores() == n
    for bad in ("0", "-1", "two", "1.5"):
        monkeypatch.setenv(threads.CORES_VAR, bad)
        with pytest.raises(ParameterError, match=f"{threads.CORES_VAR}=.*an integer >= 1"):
            threads.cores()


#: Run in a child with $BRDFKIT_CORES=1: the threads after set_variant, inside and after
#: an exr_safe block, and a report worker's (its pool of one worker: the share's one).
_CAPPED = textwrap.dedent("""
    import sys
    import drjit as dr
    import brdfkit
    from brdfkit import threads
    from brdfkit.report.executors import LocalExecutor
    brdfkit.set_variant("llvm_ad_rgb")            # nanothread starts one per core
    out = [dr.thread_count()]
    with threads.exr_safe():
        brdfkit.set_variant("llvm_ad_rgb")        # no cap inside: EXR I/O needs two
        out.append(dr.thread_count())
    out.append(dr.thread_count())
    sys.path.insert(0, sys.argv[1])                 # before the worker starts: it
    from test_threads import _count                 # imports _count (Dr.Jit's own
    ex = LocalExecutor("llvm_ad_rgb", workers=1)    # function cannot be pickled)
    try:
        fut = ex.submit(_count)
        ex.wait_first({fut})
        out.append(ex.result(fut))
    finally:
        ex.close()
    print(" ".join(map(str, out)))
""")


@pytest.mark.slow
def test_a_process_started_with_brdfkit_cores_1_and_its_workers_run_one_thread():
    """The test suite's xdist workers hand their share to every process a test starts
    (tests/conftest.py): one thread each on two cores, where nanothread would start two
    and the spare one would spin against the other worker's tests."""
    import os
    env = {**os.environ, threads.CORES_VAR: "1"}
    out = subprocess.run([sys.executable, "-c", _CAPPED, os.path.dirname(__file__)],
                         capture_output=True, text=True, timeout=300, env=env)
    assert out.returncode == 0, out.stderr
    after, inside, left, worker = map(int, out.stdout.split())
    assert (after, inside, left, worker) == (1, 2, 1, 1)


@pytest.mark.slow
def test_a_bad_brdfkit_cores_is_one_line_and_exit_2():
    import os
    exe = os.path.join(os.path.dirname(sys.executable), "brdfkit")
    out = subprocess.run([exe, "check", "lambert"], capture_output=True, text=True,
                         timeout=120, env={**os.environ, threads.CORES_VAR: "0"})
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and threads.CORES_VAR in lines[0] and "integer >= 1" in lines[0]


def test_exr_safe_gives_one_worker_thread_and_restores_the_count_after_nesting():
    import drjit as dr
    before = dr.thread_count()
    try:
        threads.limit(1)
        with threads.exr_safe():
            assert dr.thread_count() == 2
            with threads.exr_safe():
                assert dr.thread_count() == 2
            assert dr.thread_count() == 2           # the outer block still holds it
        assert dr.thread_count() == 1
        threads.limit(3)
        with threads.exr_safe():
            assert dr.thread_count() == 3           # enough already: left alone
        assert dr.thread_count() == 3
    finally:
        dr.set_thread_count(before)


def test_exr_safe_holds_the_threads_until_the_last_of_several_threads_leaves():
    import drjit as dr
    before = dr.thread_count()
    seen, inside, release = [], threading.Event(), threading.Event()

    def slow():
        with threads.exr_safe():
            inside.set()
            release.wait(10)
            seen.append(dr.thread_count())

    try:
        threads.limit(1)
        t = threading.Thread(target=slow)
        t.start()
        assert inside.wait(10)
        with threads.exr_safe():
            pass                                    # ends first: must not restore 1
        release.set()
        t.join(10)
        assert seen == [2] and dr.thread_count() == 1
    finally:
        dr.set_thread_count(before)


#: Run in a child: one Dr.Jit thread, then every EXR path brdfkit has (an image written
#: and read back, a material with an EXR bitmap texture, a scene), each timed.
_CHILD = textwrap.dedent("""
    import os, sys, time
    import numpy as np
    import brdfkit, drjit as dr, mitsuba as mi
    from brdfkit import threads
    from brdfkit.materials import resolve
    from brdfkit.render import read_exr, render, write_outputs
    brdfkit.set_variant("llvm_ad_rgb")
    threads.limit(1)
    d = sys.argv[1]
    print("ready", flush=True)
    if sys.argv[2] == "bare":                       # Mitsuba's own path, unguarded
        mi.Bitmap(np.full((4, 4, 3), 0.5, np.float32)).write(os.path.join(d, "bare.exr"))
        print("done", flush=True)
        sys.exit(0)
    with threads.exr_safe():
        mi.Bitmap(np.full((4, 4, 3), 0.25, np.float32)).write(os.path.join(d, "tex.exr"))
    assert dr.thread_count() == 1
    m = resolve('{"type": "diffuse", "reflectance": {"type": "bitmap", "filename": "%s"}}'
                % os.path.join(d, "tex.exr"))
    m.load()
    res = render("point", m, spp=4, res=8, progress=False)
    write_outputs(res, os.path.join(d, "out"))
    img = read_exr(os.path.join(d, "out", "image.exr"))
    assert img.shape == (8, 8, 3) and dr.thread_count() == 1
    print("done", flush=True)
""")


def _run_child(tmp_path, mode, limit_s):
    """(finished, seconds after the child's imports): the child is killed at ``limit_s``."""
    p = subprocess.Popen([sys.executable, "-c", _CHILD, str(tmp_path), mode],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "ready", p.stderr.read()
        t0 = time.monotonic()
        try:
            out, err = p.communicate(timeout=limit_s)
        except subprocess.TimeoutExpired:
            return False, time.monotonic() - t0
        assert p.returncode == 0, err
        return "done" in out, time.monotonic() - t0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


@pytest.mark.slow
def test_with_one_thread_every_exr_path_of_brdfkit_finishes(tmp_path):
    finished, _ = _run_child(tmp_path, "guarded", 120)
    assert finished


@pytest.mark.slow
def test_mitsuba_itself_still_hangs_on_an_exr_write_with_one_thread(tmp_path):
    """Why the guard exists (Mitsuba 3.9.1): when this fails, Mitsuba has mended its
    EXR thread pool and :func:`brdfkit.threads.exr_safe` may go.  A 4 x 4 write takes
    milliseconds (the clock starts after the child's imports); 2 s without an answer is
    the deadlock."""
    finished, _ = _run_child(tmp_path, "bare", 2)
    assert not finished


_FLUSHED = textwrap.dedent("""
    import brdfkit, mitsuba as mi
    from brdfkit import threads
    from brdfkit.materials import resolve
    from brdfkit.render import render
    from brdfkit.validate import sampling
    brdfkit.set_variant("llvm_ad_rgb")
    threads.limit(1)
    render("point", resolve("phong-brdf"), spp=4, res=16, progress=False)
    rec = sampling.sampling(mi.load_dict({"type": "phong", "sampling": "cosine",
                                          "diffuse_reflectance": 0.0, "exponent": 10}), seed=1)
    print(" ".join(repr(r["sampled_mass"]) for r in rec.figures["per_angle"]))
""")


@pytest.mark.slow
def test_a_sample_whose_eval_is_denormal_counts_whatever_thread_flushed_its_weight():
    """With one thread, after a render, some kernels run under nanothread's
    flush-to-zero and some not: a Phong lobe's eval of 1e-39 beside a weight flushed
    to 0 made 37 of 3 million correct samples 'rejections' (sampled mass 0.99998)."""
    out = subprocess.run([sys.executable, "-c", _FLUSHED], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    assert [float(m) for m in out.stdout.split()] == [1.0, 1.0, 1.0]


_FLUSH_PROBE = textwrap.dedent("""
    import sys
    import drjit as dr
    import mitsuba as mi
    import numpy as np
    import brdfkit
    from brdfkit import threads
    brdfkit.set_variant("llvm_ad_rgb")
    threads.limit(int(sys.argv[1]))

    def flushed():     # the fraction of 2^20 products 1e-39 * 1 a launch flushes to 0
        x = dr.opaque(mi.Float, 1e-39, 1 << 20) * dr.opaque(mi.Float, 1.0)
        return float((np.array(x) == 0).mean())

    mode = threads.mxcsr()
    out = [flushed()]
    with threads.denormals_flushed():
        with threads.denormals_flushed():
            out.append(flushed())
        out.append(int(threads.mxcsr() & threads.FTZ_DAZ == threads.FTZ_DAZ))
    out += [flushed(), int(threads.mxcsr() & ~0x3F == mode & ~0x3F)]   # control bits
    print(" ".join(map(str, out)))
""")


@pytest.mark.skipif(threads.mxcsr() is None, reason="MXCSR is x86-64 Linux's")
def test_inside_denormals_flushed_the_calling_thread_computes_as_nanothreads_workers_do():
    """nanothread's workers flush denormals (two threads: the launch's blocks run on
    them); the calling thread, which runs every launch when there is one thread, does
    not, unless inside denormals_flushed (nested too), which restores the thread's
    MXCSR after.  Each in a fresh process: a pool that shrank may still run a block."""
    def probe(n):
        out = subprocess.run([sys.executable, "-c", _FLUSH_PROBE, str(n)], capture_output=True,
                             text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        return [float(v) for v in out.stdout.split()]
    assert probe(2)[0] == 1.0
    assert probe(1) == [0.0, 1.0, 1.0, 0.0, 1.0]


def test_brdfkits_entry_points_run_flushed():
    """The checks, validate, render, the studies, report jobs: each in denormals_flushed."""
    from brdfkit import render, validate
    from brdfkit.report import jobs
    from brdfkit.studies import convergence, fit, measured, select, stability
    from brdfkit.validate import energy, finite, reciprocity, sampling
    entry = [validate.validate, energy.energy, reciprocity.reciprocity, sampling.sampling,
             finite.finite, render.render, jobs.run_job, convergence.run, fit.run,
             measured.run, measured.run_part, select.run, stability.run, stability.run_part]
    for func in entry:
        assert func.__code__ is threads.flushing_denormals(func.__wrapped__).__code__, func


def _count():
    import drjit as dr
    return dr.thread_count()


def test_the_report_pools_workers_run_their_share_of_threads():
    from brdfkit.report.executors import LocalExecutor
    ex = LocalExecutor("llvm_ad_rgb", workers=2)
    try:
        futs = {ex.submit(_count) for _ in range(2)}
        left = set(futs)
        while left:
            _, left = ex.wait_first(left)
        assert {ex.result(f) for f in futs} == {threads.per_worker(2)}
    finally:
        ex.close()
