# Sourced by the scripts' Python steps (python_test.sh, daemon_smoke.sh):
# sets `py`, the Python they install their packages into and run with, and
# `pip_install`. Inside an activated virtual environment ($VIRTUAL_ENV) that
# environment's python3. Otherwise a virtual environment of the build's own,
# ${CARGO_TARGET_DIR:-target}/python-venv, made on first use and kept with
# the build (made again if it no longer runs, e.g. after the Python it was
# made from went away), so the tests never install into the system's or the
# user's own Python.
if [ -n "${VIRTUAL_ENV:-}" ]; then
    py="$VIRTUAL_ENV/bin/python"
    [ -x "$py" ] || py=python3
else
    venv="${CARGO_TARGET_DIR:-target}/python-venv"
    # Absolute, as the scripts run it from other folders too.
    case "$venv" in /*) ;; *) venv="$PWD/$venv" ;; esac
    if ! "$venv/bin/python" -c 'import pip' 2>/dev/null; then
        rm -rf "$venv"
        mkdir -p "$(dirname "$venv")"
        if ! python3 -m venv "$venv"; then
            echo "error: 'python3 -m venv $venv' failed; install Python's venv module (Debian: apt-get install python3-venv) or run in an activated virtual environment" >&2
            exit 1
        fi
    fi
    py="$venv/bin/python"
fi
pip_install() {
    "$py" -m pip install --quiet --disable-pip-version-check --root-user-action=ignore "$@"
}
