# Sourced by demo.sh and test.sh: make .venv and install the project into it when needed.
# Usage: source scripts/bootstrap.sh runtime|test   ("test" adds the test dependencies).
# Always name one: a sourced script without arguments would see the caller's arguments.
set -euo pipefail
_extra="${1:?bootstrap.sh needs runtime or test}"
[ "$_extra" = runtime ] && _extra=""
_python="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
    echo "bootstrap: creating .venv" >&2
    "$_python" -m venv .venv
fi
_spec="."
[ -n "$_extra" ] && _spec=".[$_extra]"
_stamp=".venv/.installed-${_extra:-runtime}"
_hash=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ ! -f "$_stamp" ] || [ "$(cat "$_stamp")" != "$_hash" ]; then
    echo "bootstrap: installing $_spec into .venv" >&2
    .venv/bin/python -m pip install -q --disable-pip-version-check --upgrade pip >&2
    .venv/bin/python -m pip install -q --disable-pip-version-check -e "$_spec" >&2
    echo "$_hash" > "$_stamp"
fi
