#!/usr/bin/env bash
# Smoke test of brdfkit as a user installs it: build the sdist and, from it, the wheel
# (python -m build); check both hold the scenes, the report template and the default
# spec; install the wheel into a fresh virtual environment outside the source tree; run
# every command from another folder and check the files each one writes; run the
# contract suite (the pytest plugin) on a user's plugin file there.
#   bash scripts/wheel_smoke.sh         (after scripts/setup.sh --test; about 2 min, 2 cores)
# Exits non-zero on the first failure.  KEEP=1 keeps the temporary folder.
set -euo pipefail
cd "$(dirname "$0")/.."
SRC=$(pwd)
PY=${PYTHON:-python3}

work=$(mktemp -d "${TMPDIR:-/tmp}/brdfkit-smoke.XXXXXX")
chmod 755 "$work"
finish() {
    rc=$?
    if [ "$rc" != 0 ] || [ "${KEEP:-0}" = 1 ]; then echo "smoke: kept $work" >&2
    else rm -rf "$work"; fi
    [ "$rc" = 0 ] && echo "smoke: all commands passed" || echo "smoke: FAILED (exit $rc)" >&2
    exit "$rc"
}
trap finish EXIT
fail() { echo "smoke: FAIL: $*" >&2; exit 1; }
need() { for f in "$@"; do [ -s "$f" ] || fail "missing output file $f"; done; }
step() { echo "smoke: $*"; }

# 1. sdist and wheel, without setuptools warnings.
step "building sdist and wheel"
.venv/bin/python -m build --outdir "$work/dist" . >"$work/build.log" 2>&1 ||
    { tail -40 "$work/build.log"; fail "python -m build"; }
if grep -i "warn" "$work/build.log" | grep -v "byte-compiling is disabled"; then
    fail "warnings while building (full log: $work/build.log)"
fi
sdist=$(ls "$work"/dist/brdfkit-*.tar.gz)
wheel=$(ls "$work"/dist/brdfkit-*.whl)

# 2. Their contents: every package, the scenes, the template, the default spec.
step "checking the contents of $(basename "$sdist") and $(basename "$wheel")"
"$PY" - "$sdist" "$wheel" "$SRC" <<'EOF' || fail "sdist or wheel contents"
import os, sys, tarfile, zipfile
sdist, wheel, src = sys.argv[1:]
scenes = sorted(f for f in os.listdir(os.path.join(src, "scenes")) if f.endswith(".xml"))
packages = sorted(os.path.relpath(d, src).replace(os.sep, "/")
                  for top in ("brdfkit", "mitsuba_plugins")
                  for d, _, files in os.walk(os.path.join(src, top)) if "__init__.py" in files)
with tarfile.open(sdist) as t:
    in_sdist = {n.split("/", 1)[1] for n in t.getnames() if "/" in n}
in_wheel = set(zipfile.ZipFile(wheel).namelist())
want_sdist = {"pyproject.toml", "README.md", "brdfkit/report/template.html",
              "brdfkit/data/default.toml", *(f"scenes/{s}" for s in scenes),
              *(f"{p}/__init__.py" for p in packages)}
want_wheel = {"brdfkit/report/template.html", "brdfkit/data/default.toml",
              "brdfkit/data/scenes/__init__.py", *(f"brdfkit/data/scenes/{s}" for s in scenes),
              *(f"{p}/__init__.py" for p in packages)}
missing = sorted(f"sdist: {m}" for m in want_sdist - in_sdist)
missing += sorted(f"wheel: {m}" for m in want_wheel - in_wheel)
print(f"  {len(scenes)} scenes, packages {', '.join(packages)}")
print("\n".join(f"  missing {m}" for m in missing))
sys.exit(1 if missing else 0)
EOF

# 3. A fresh virtual environment outside the source tree, with the wheel.
step "installing the wheel into $work/venv"
"$PY" -m venv "$work/venv"
"$work/venv/bin/python" -m pip install -q "$wheel" || fail "pip install of the wheel"
bk="$work/venv/bin/brdfkit"

# 4. Every command, from another folder.
run="$work/run"
mkdir -p "$run"
cd "$run"
export BRDFKIT_CACHE="$work/cache" MPLBACKEND=Agg
unset BRDFKIT_SCENES
"$work/venv/bin/python" - "$work/venv" <<'EOF' || fail "brdfkit imported from outside the venv"
import sys, brdfkit, brdfkit.scenes as s
venv = sys.argv[1]
print("  brdfkit from", brdfkit.__file__, "; scenes in", s.SCENE_DIR)
sys.exit(0 if brdfkit.__file__.startswith(venv) and s.SCENE_DIR.startswith(venv) else 1)
EOF

step "brdfkit doctor";    "$bk" doctor >doctor.txt;   cat doctor.txt
step "brdfkit materials"; "$bk" materials >materials.txt
grep -q "^lambert" materials.txt || fail "lambert not in brdfkit materials"
step "brdfkit scenes";    "$bk" scenes >scenes.txt;   cat scenes.txt
for s in directional point spot studio sky interreflection furnace; do
    grep -q "^$s " scenes.txt || fail "scene $s not listed by brdfkit scenes"
done
step "brdfkit check";     "$bk" check lambert ggx-0.1 --json check.json
need check.json
step "brdfkit render"
"$bk" render --scene point --spp 4 --res 16 --out render --reference ggx-0.1 \
    --reference-spp 16 lambert ggx-0.1
need render/panel.png render/comparison.json render/lambert/image.exr \
    render/lambert/image.png render/ggx-0.1/difference.png render/reference/image.exr
step "brdfkit render of a user's scene (no <default>, no integrator)"
cat >user.xml <<'EOF'
<scene version="3.0.0">
    <sensor type="perspective">
        <transform name="to_world"><lookat origin="0, 0, 4.5" target="0, 0, 0" up="0, 1, 0"/>
        </transform>
        <film type="hdrfilm"><integer name="width" value="24"/><integer name="height" value="16"/>
        </film>
    </sensor>
    <shape type="sphere"><bsdf type="diffuse" id="material"/></shape>
    <emitter type="constant"/>
</scene>
EOF
"$bk" render --scene user.xml --spp 2 --out user lambert
need user/panel.png user/lambert/image.exr
step "brdfkit render of a malformed scene (must exit 2)"
printf '<scene version="3.0.0">\n  <bsdf id="material">\n</scene>\n' >bad.xml
set +e; "$bk" render --scene bad.xml lambert 2>bad.err; rc=$?; set -e
cat bad.err
[ "$rc" = 2 ] && [ "$(wc -l <bad.err)" = 1 ] && grep -q "line 3, column 3" bad.err ||
    fail "malformed scene: exit $rc (want 2 with one line naming line 3, column 3)"

step "brdfkit study fit"
"$bk" study fit ggx-0.1 --out study-fit --json study-fit.json
step "brdfkit study convergence"
"$bk" study convergence --scene point --res 16 --reference-spp 64 --out study-convergence \
    --json study-convergence.json lambert
step "brdfkit study select"
"$bk" study select --scene point --tolerance 5 --out study-select --json study-select.json \
    ggx-0.1
step "brdfkit study stability (llvm_ad_rgb only)"
"$bk" study stability --variants llvm_ad_rgb --out study-stability --json study-stability.json
step "measured BRDFs: a MERL table written, checked in llvm_ad_spectral, brdfkit study measured"
mkdir -p merl
"$work/venv/bin/python" -c "import brdfkit; brdfkit.set_variant('llvm_ad_rgb')
from brdfkit.measured import write_merl
write_merl({'type': 'ward', 'alpha': 0.2, 'diffuse_reflectance': 0.3,
            'specular_reflectance': 0.5}, 'merl/ward-0.2.binary')" || fail "write_merl"
"$bk" check --variant llvm_ad_spectral \
    '{"type": "merl", "filename": "merl/ward-0.2.binary", "sampling": "importance"}' \
    >merl-check.txt || { cat merl-check.txt; fail "check of merl in llvm_ad_spectral"; }
"$bk" study measured merl --model lambert --model ward --scene point --res 16 \
    --reference-spp 32 --out study-measured --json study-measured.json
grep -q '"fastest"' study-measured.json || fail "study measured: no fastest in the select matrix"
for s in fit convergence select stability measured; do
    need "study-$s.json"
    ls "study-$s"/*.png >/dev/null 2>&1 || fail "no figure in study-$s/"
done

step "brdfkit report (a tiny spec)"
cat >tiny.toml <<'EOF'
name = "tiny"
materials = ["lambert", "ggx-0.1"]
scenes = ["point"]
checks = ["finite"]
studies = []
[render]
spp = 4
res = 16
reference = "ggx-0.1"
reference_spp = 16
EOF
"$bk" report tiny.toml --out report
need report/index.html report/results.json

step "the contract suite on a user's plugin (the pytest11 plugin, one line in a test file)"
"$work/venv/bin/python" -m pip install -q pytest || fail "pip install pytest"
"$PY" -c "import sys; sys.path.insert(0, sys.argv[1]); import user_plugin
open('halfway.py', 'w').write(user_plugin.SOURCE)" "$SRC/tests"
cat >test_halfway.py <<'EOF'
from brdfkit.contract import suite
TestHalfway = suite({"type": "halfway"}, plugin="halfway.py", variants=("llvm_ad_rgb",))
EOF
"$work/venv/bin/python" -m pytest -p no:cacheprovider -m bsdf_contract test_halfway.py \
    >contract.txt 2>&1 || { cat contract.txt; fail "the contract suite on halfway.py"; }
tail -1 contract.txt
grep -q "brdfkit contract suite: brdfkit" contract.txt || fail "no pytest plugin header"
grep -q "10 passed, 1 skipped" contract.txt || fail "contract: want 10 passed, 1 skipped"
