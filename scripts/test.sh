#!/usr/bin/env bash
# Install everything the tests need (venv, packages, Chromium) and run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/bootstrap.sh test
if ! command -v chromium >/dev/null 2>&1 && [ ! -x /usr/bin/chromium ]; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        echo "test: installing Chromium for the browser tests" >&2
        apt-get update -q >&2 && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium >&2
    else
        echo "test: Chromium is missing and cannot be installed here; browser tests will fail" >&2
    fi
fi
exec .venv/bin/python -m pytest "$@"
