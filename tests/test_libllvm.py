"""Finding a libLLVM Dr.Jit 1.5 can use by trying it, and the message when there is none."""

import os
import subprocess
import sys

import pytest

from brdfkit import libllvm
from brdfkit.errors import EnvironmentProblem

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(autouse=True)
def private_verdict_cache(tmp_path, monkeypatch):
    """Each test gets its own verdict cache and no inherited 'already passed' marker."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    monkeypatch.delenv(libllvm.PASSED_VAR, raising=False)


@pytest.mark.parametrize("name, version", [
    ("/usr/lib/x86_64-linux-gnu/libLLVM-14.so.1", 14),
    ("/usr/lib/x86_64-linux-gnu/libLLVM-15.so", 15),
    ("/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1", 19),
    ("/usr/lib/llvm-17/lib/libLLVM.so", 17),
    ("/opt/homebrew/opt/llvm/lib/libLLVM.dylib", None),
])
def test_version_from_file_name(name, version):
    assert libllvm.llvm_version(name) == version


def test_only_versions_below_15_are_known_bad_without_a_probe():
    assert "refused" in libllvm.known_bad(14)
    assert libllvm.known_bad(15) is None and libllvm.known_bad(19) is None
    assert libllvm.known_bad(None) is None


def _fake_libs(tmp_path, names):
    for n in names:
        (tmp_path / n).write_bytes(b"")
    return (str(tmp_path),)


def _stub(failing, calls=None):
    """A probe that fails, as LLVM 15's abort does, for the versions in ``failing``."""
    def prober(path):
        if calls is not None:
            calls.append(os.path.basename(path))
        if libllvm.llvm_version(path) in failing:
            return False, "the probe kernel killed Dr.Jit (SIGABRT): LLVM ERROR: Cannot select"
        return True, None
    return prober


def test_finder_refuses_15_on_a_cpu_without_avx512(tmp_path):
    """The machine of the fresh-machine report: AVX2 only, 14 and 15 installed."""
    dirs = _fake_libs(tmp_path, ["libLLVM-14.so.1", "libLLVM-15.so.1"])
    calls = []
    with pytest.raises(EnvironmentProblem) as err:
        libllvm.find_libllvm(env={}, dirs=dirs, prober=_stub({15}, calls))
    msg = str(err.value)
    assert "apt-get install libllvm19" in msg and "Cannot select" in msg and "refused" in msg
    assert calls == ["libLLVM-15.so.1"]          # 14 is skipped, 15 is tried


def test_search_picks_the_newest_that_passes_and_probes_no_further(tmp_path):
    dirs = _fake_libs(tmp_path, ["libLLVM-14.so.1", "libLLVM-15.so.1", "libLLVM-17.so.1",
                                 "libLLVM.so.19.1"])
    calls = []
    got = libllvm.find_libllvm(env={}, dirs=dirs, prober=_stub({19}, calls))
    assert got.endswith("libLLVM-17.so.1")       # 19 fails its probe here
    assert calls == ["libLLVM.so.19.1", "libLLVM-17.so.1"]


def test_no_version_is_accepted_without_a_probe(tmp_path):
    dirs = _fake_libs(tmp_path, ["libLLVM.so.19.1"])
    with pytest.raises(EnvironmentProblem, match="libLLVM.so.19.1"):
        libllvm.find_libllvm(env={}, dirs=dirs, prober=lambda p: (False, "stub says no"))
    # and the real probe refuses an empty file that only looks like LLVM 19
    with pytest.raises(EnvironmentProblem, match="probe"):
        libllvm.find_libllvm(env={}, dirs=dirs)


def test_no_library_at_all_names_the_fix(tmp_path):
    with pytest.raises(EnvironmentProblem, match="apt-get install libllvm19"):
        libllvm.find_libllvm(env={}, dirs=(str(tmp_path),), prober=_stub(set()))


def test_env_var_is_probed_and_checked(tmp_path):
    lib = tmp_path / "libLLVM-18.so"
    lib.write_bytes(b"")
    env = {"DRJIT_LIBLLVM_PATH": str(lib)}
    assert libllvm.find_libllvm(env=env, prober=_stub(set())) == str(lib)
    with pytest.raises(EnvironmentProblem, match="Cannot select"):
        libllvm.find_libllvm(env=env, prober=_stub({18}))
    with pytest.raises(EnvironmentProblem, match="does not exist"):
        libllvm.find_libllvm(env={"DRJIT_LIBLLVM_PATH": str(tmp_path / "missing.so")})
    bad = tmp_path / "libLLVM-14.so"
    bad.write_bytes(b"")
    with pytest.raises(EnvironmentProblem, match="refused"):
        libllvm.find_libllvm(env={"DRJIT_LIBLLVM_PATH": str(bad)}, prober=_stub(set()))


def test_verdicts_are_cached_per_file_and_a_changed_file_is_probed_again(tmp_path, monkeypatch):
    lib = tmp_path / "libLLVM-18.so"
    lib.write_bytes(b"x")
    runs = []
    monkeypatch.setattr(libllvm, "run_probe", lambda p: runs.append(p) or (False, "no"))
    assert libllvm.probe(str(lib)) == (False, "no")
    assert libllvm.probe(str(lib)) == (False, "no")
    assert len(runs) == 1
    lib.write_bytes(b"xy")                       # another size: another library
    libllvm.probe(str(lib))
    assert len(runs) == 2
    os.utime(lib, (1e9, 1e9))                    # another mtime too
    libllvm.probe(str(lib))
    assert len(runs) == 3


def test_an_unwritable_cache_costs_only_a_probe(tmp_path, monkeypatch):
    ro = tmp_path / "ro"
    ro.write_text("a file, not a folder")
    monkeypatch.setenv("XDG_CACHE_HOME", str(ro))
    lib = tmp_path / "libLLVM-18.so"
    lib.write_bytes(b"x")
    monkeypatch.setattr(libllvm, "run_probe", lambda p: (True, None))
    assert libllvm.probe(str(lib)) == (True, None)


def _installed():
    """Every libLLVM on this machine with its version, as the finder sees them."""
    return libllvm.candidates(libllvm.SEARCH_DIRS)


@pytest.mark.slow
def test_the_probe_agrees_with_every_installed_library_and_with_the_finder():
    """The real probe on every libLLVM here (a child process each; 15 really aborts)."""
    found = _installed()
    if not found:
        pytest.skip("no libLLVM installed")
    verdicts = {p: libllvm.run_probe(p) for p, v in found if libllvm.known_bad(v) is None}
    for path, version in found:
        if path not in verdicts:
            continue
        ok, reason = verdicts[path]
        if version is not None and version >= 16:
            assert ok, f"{path}: {reason}"
        if version == 15 and platform_is_x86():
            assert not ok and "Cannot select" in reason, (path, reason)
    passing = [p for p, v in found if verdicts.get(p, (False,))[0]]
    if not passing:
        with pytest.raises(EnvironmentProblem):
            libllvm.find_libllvm(env={}, dirs=libllvm.SEARCH_DIRS)
        return
    assert os.path.realpath(libllvm.find_libllvm(env={}, dirs=libllvm.SEARCH_DIRS)) == \
        os.path.realpath(passing[0])


def platform_is_x86():
    import platform
    return platform.machine() in ("x86_64", "AMD64", "i686")


def _link_libs(tmp_path, versions):
    """A library folder holding links to this machine's libLLVM of these versions."""
    folder = tmp_path / "lib"
    folder.mkdir()
    for path, version in _installed():
        if version in versions and not os.path.exists(folder / os.path.basename(path)):
            os.symlink(os.path.realpath(path), folder / f"libLLVM-{version}.so.1")
    got = {libllvm.llvm_version(str(p)) for p in folder.iterdir()}
    if got != set(versions):
        pytest.skip(f"this machine lacks libLLVM {sorted(set(versions) - got)}")
    return folder


def _env(tmp_path, **extra):
    env = {k: v for k, v in os.environ.items()
           if k not in (libllvm.ENV_VAR, libllvm.PASSED_VAR)}
    env.update(XDG_CACHE_HOME=str(tmp_path / "cache"), **extra)
    return env


def _setup_step(tmp_path, folder):
    """Run scripts/libllvm.sh (setup's libLLVM step) searching only ``folder``, with an
    ``apt-get`` on PATH that records what it is asked and installs nothing."""
    fakebin = tmp_path / "bin"
    fakebin.mkdir()
    log = tmp_path / "apt.log"
    (fakebin / "apt-get").write_text(f'#!/bin/sh\necho "$@" >> {log}\n')
    (fakebin / "apt-get").chmod(0o755)
    env = _env(tmp_path, BRDFKIT_LIBLLVM_DIRS=str(folder),
               PATH=f"{fakebin}{os.pathsep}{os.environ['PATH']}")
    r = subprocess.run(["bash", os.path.join(ROOT, "scripts", "libllvm.sh"), sys.executable],
                       capture_output=True, text=True, env=env, timeout=300)
    return r, (log.read_text() if log.exists() else None)


@pytest.mark.slow
def test_setup_installs_libllvm19_when_only_14_and_15_are_there(tmp_path):
    """With a folder of only 14 and 15, setup says why each is rejected, one line each,
    and asks apt-get for libllvm19."""
    if os.geteuid() != 0:
        pytest.skip("setup calls apt-get directly only as root")
    r, apt = _setup_step(tmp_path, _link_libs(tmp_path, (14, 15)))
    out = r.stdout + r.stderr
    assert apt is not None and "install -y -qq libllvm19" in apt, out
    assert r.returncode != 0                     # the fake apt-get installed nothing
    before = r.stdout.split("installing libllvm19")[0]
    rejected = [ln for ln in before.splitlines() if ln.startswith("libLLVM: rejected")]
    assert len(rejected) == 2, out
    assert any("libLLVM-15" in ln and "Cannot select" in ln for ln in rejected), out
    assert any("libLLVM-14" in ln and "refused" in ln for ln in rejected), out


@pytest.mark.slow
def test_setup_installs_nothing_when_a_library_passes(tmp_path):
    if os.geteuid() != 0:
        pytest.skip("setup calls apt-get directly only as root")
    # a library the real probe passes (19 here; Debian's 16.0.6 aborts as 15 does)
    passing = [(p, v) for p, v in _installed() if v and v >= 16 and libllvm.probe(p)[0]]
    if not passing:
        pytest.skip("no libLLVM here passes the probe")
    versions = {passing[0][1]} | {v for _, v in _installed() if v in (14, 15)}
    r, apt = _setup_step(tmp_path, _link_libs(tmp_path, versions))
    assert r.returncode == 0, r.stdout + r.stderr
    assert "using" in r.stdout and apt is None


def _run(code, **env):
    full = dict(os.environ, **env)
    full.pop(libllvm.PASSED_VAR, None)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=full, timeout=120)


def test_set_variant_gives_a_clear_error_not_an_abort(tmp_path):
    """With DRJIT_LIBLLVM_PATH at a file that is no library, set_variant raises our error."""
    fake = tmp_path / "libLLVM-19.so"
    fake.write_bytes(b"not a library")
    r = _run("import brdfkit\n"
             "try:\n    brdfkit.set_variant('llvm_ad_rgb')\n"
             "except brdfkit.EnvironmentProblem as e:\n    print('CAUGHT', e)\n",
             DRJIT_LIBLLVM_PATH=str(fake), XDG_CACHE_HOME=str(tmp_path / "cache"))
    assert r.returncode == 0, r.stderr
    assert "CAUGHT" in r.stdout and "apt-get install libllvm19" in r.stdout


@pytest.mark.slow
def test_cli_exit_code_2_without_llvm(tmp_path):
    r = subprocess.run([sys.executable, "-m", "brdfkit.cli", "check", "lambert"],
                       capture_output=True, text=True, timeout=120,
                       env=_env(tmp_path, DRJIT_LIBLLVM_PATH=str(tmp_path / "none.so")))
    assert r.returncode == 2
    assert "libllvm19" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.slow
def test_cli_with_only_14_and_15_is_one_line_and_exit_2_not_an_abort(tmp_path):
    """The fresh machine's report: every command stopped with the fix, never LLVM ERROR."""
    folder = _link_libs(tmp_path, (14, 15))
    for argv in (["check", "lambert"], ["report", "--out", str(tmp_path / "r")]):
        r = subprocess.run([sys.executable, "-m", "brdfkit.cli", *argv], capture_output=True,
                           text=True, timeout=120, cwd=tmp_path,
                           env=_env(tmp_path, BRDFKIT_LIBLLVM_DIRS=str(folder)))
        assert r.returncode == 2, (argv, r.stdout, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "apt-get install libllvm19" in lines[0], r.stderr
        assert "Cannot select" in lines[0]           # says why 15 was rejected
    # and Dr.Jit given the bad library directly is stopped by the probe, not aborted
    lib15 = next(str(p) for p in folder.iterdir() if "15" in p.name)
    r = subprocess.run([sys.executable, "-m", "brdfkit.cli", "check", "lambert"],
                       capture_output=True, text=True, timeout=120,
                       env=_env(tmp_path, DRJIT_LIBLLVM_PATH=lib15))
    assert r.returncode == 2 and "Cannot select" in r.stderr, r.stderr


@pytest.mark.slow
def test_doctor_lists_every_library_with_its_verdict(tmp_path):
    lib = tmp_path / "libLLVM-15.so.1"
    lib.write_bytes(b"")
    r = subprocess.run([sys.executable, "-m", "brdfkit.cli", "doctor"], capture_output=True,
                       text=True, timeout=120,
                       env=_env(tmp_path, BRDFKIT_LIBLLVM_DIRS=str(tmp_path)))
    assert r.returncode == 0, r.stderr
    assert f"found {lib} (fails the probe" in r.stdout, r.stdout
    assert "libLLVM in use   none usable" in r.stdout


@pytest.mark.slow
def test_set_variant_is_idempotent_and_switches():
    import mitsuba as mi

    import brdfkit
    for name in ("llvm_ad_rgb", "llvm_ad_rgb", "scalar_rgb", "llvm_ad_rgb"):
        assert brdfkit.set_variant(name) == name
        assert mi.variant() == name
        assert mi.load_dict({"type": "phong"}).m_flags > 0


def test_unknown_variant_names_the_allowed_ones():
    import brdfkit
    with pytest.raises(brdfkit.ParameterError, match="llvm_ad_rgb"):
        brdfkit.set_variant("llvm_ad_rgbx")
