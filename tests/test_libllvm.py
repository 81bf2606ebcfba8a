"""Finding a libLLVM Dr.Jit 1.5 can use, and the message when there is none."""

import os
import subprocess
import sys

import pytest

from brdfkit import libllvm
from brdfkit.errors import EnvironmentProblem


@pytest.mark.parametrize("name, version", [
    ("/usr/lib/x86_64-linux-gnu/libLLVM-14.so.1", 14),
    ("/usr/lib/x86_64-linux-gnu/libLLVM-15.so", 15),
    ("/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1", 19),
    ("/usr/lib/llvm-17/lib/libLLVM.so", 17),
    ("/opt/homebrew/opt/llvm/lib/libLLVM.dylib", None),
])
def test_version_from_file_name(name, version):
    assert libllvm.llvm_version(name) == version


def test_known_bad_versions_are_refused():
    assert "refused" in libllvm.why_unusable(14, avx512=False)
    assert "AVX-512" in libllvm.why_unusable(15, avx512=True)
    assert libllvm.why_unusable(15, avx512=False) is None
    assert libllvm.why_unusable(19, avx512=True) is None


def _fake_libs(tmp_path, names):
    for n in names:
        (tmp_path / n).write_bytes(b"")
    return (str(tmp_path),)


def test_search_picks_newest_usable(tmp_path):
    dirs = _fake_libs(tmp_path, ["libLLVM-14.so.1", "libLLVM-15.so.1", "libLLVM-17.so.1",
                                 "libLLVM.so.19.1"])
    assert libllvm.find_libllvm(env={}, dirs=dirs, avx512=True).endswith("libLLVM.so.19.1")


def test_search_skips_15_on_avx512_only(tmp_path):
    dirs = _fake_libs(tmp_path, ["libLLVM-14.so.1", "libLLVM-15.so.1"])
    assert libllvm.find_libllvm(env={}, dirs=dirs, avx512=False).endswith("libLLVM-15.so.1")
    with pytest.raises(EnvironmentProblem) as err:
        libllvm.find_libllvm(env={}, dirs=dirs, avx512=True)
    msg = str(err.value)
    assert "apt-get install libllvm19" in msg and "scalar_rgb" in msg and "AVX-512" in msg


def test_no_library_at_all_names_the_fix(tmp_path):
    with pytest.raises(EnvironmentProblem, match="apt-get install libllvm19"):
        libllvm.find_libllvm(env={}, dirs=(str(tmp_path),), avx512=True)


def test_env_var_is_honoured_and_checked(tmp_path):
    lib = tmp_path / "libLLVM-18.so"
    lib.write_bytes(b"")
    assert libllvm.find_libllvm(env={"DRJIT_LIBLLVM_PATH": str(lib)}) == str(lib)
    with pytest.raises(EnvironmentProblem, match="does not exist"):
        libllvm.find_libllvm(env={"DRJIT_LIBLLVM_PATH": str(tmp_path / "missing.so")})
    bad = tmp_path / "libLLVM-14.so"
    bad.write_bytes(b"")
    with pytest.raises(EnvironmentProblem, match="refused"):
        libllvm.find_libllvm(env={"DRJIT_LIBLLVM_PATH": str(bad)})


def _run(code, **env):
    full = dict(os.environ, **env)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=full, timeout=120)


def test_set_variant_gives_a_clear_error_not_an_abort(tmp_path):
    """With DRJIT_LIBLLVM_PATH at a file that is no library, set_variant raises our error."""
    fake = tmp_path / "libLLVM-19.so"
    fake.write_bytes(b"not a library")
    r = _run("import brdfkit\n"
             "try:\n    brdfkit.set_variant('llvm_ad_rgb')\n"
             "except brdfkit.EnvironmentProblem as e:\n    print('CAUGHT', e)\n",
             DRJIT_LIBLLVM_PATH=str(fake))
    assert r.returncode == 0, r.stderr
    assert "CAUGHT" in r.stdout and "apt-get install libllvm19" in r.stdout


def test_cli_exit_code_2_without_llvm(tmp_path):
    r = subprocess.run([sys.executable, "-m", "brdfkit.cli", "check", "lambert"],
                       capture_output=True, text=True, timeout=120,
                       env=dict(os.environ, DRJIT_LIBLLVM_PATH=str(tmp_path / "none.so")))
    assert r.returncode == 2
    assert "libllvm19" in r.stderr and "Traceback" not in r.stderr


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
