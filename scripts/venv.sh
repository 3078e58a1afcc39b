# The test environment, sourced by scripts/test.sh and scripts/test-python.sh: a virtual
# environment in target/venv (made once, then reused; BALLBOT_VENV moves it) holding the one
# list of test dependencies, bindings/pyproject.toml's: its build system (maturin), the
# package's dependencies and its `test` extra, with the extras BALLBOT_TEST_EXTRAS names
# (default "mujoco,ray,pinocchio": the MuJoCo, Ray and live Pinocchio tests; "" leaves them
# out, and they skip). Needs
# only a Python >= 3.9 with its venv module. Its python3 comes first on PATH for the rest of
# the run: the Rust tests that read logs with Python's mcap use it too.
VENV="${BALLBOT_VENV:-$PWD/target/venv}"
if [ ! -x "$VENV/bin/python" ]; then
    echo "== making the test environment $VENV"
    "${PYTHON:-python3}" -m venv "$VENV"
fi
"$VENV/bin/python" -c "import tomllib" 2>/dev/null \
    || "$VENV/bin/python" -m pip install --disable-pip-version-check --no-input -q "tomli>=2"
mkdir -p target
"$VENV/bin/python" - "${BALLBOT_TEST_EXTRAS-mujoco,ray,pinocchio}" > target/test-requirements.txt <<'PY'
import sys
try:
    import tomllib
except ImportError:
    import tomli as tomllib
with open("bindings/pyproject.toml", "rb") as f:
    p = tomllib.load(f)
reqs = p["build-system"]["requires"] + p["project"]["dependencies"]
for extra in ["test"] + [e for e in sys.argv[1].split(",") if e]:
    reqs += p["project"]["optional-dependencies"][extra]
print("\n".join(reqs))
PY
if ! cmp -s target/test-requirements.txt "$VENV/.test-requirements"; then
    echo "== installing the test dependencies into $VENV: $(tr '\n' ' ' < target/test-requirements.txt)"
    "$VENV/bin/python" -m pip install --disable-pip-version-check --no-input -q -r target/test-requirements.txt
    cp target/test-requirements.txt "$VENV/.test-requirements"
fi
export PATH="$VENV/bin:$PATH"
export PYTHON="$VENV/bin/python"
