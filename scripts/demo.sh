#!/usr/bin/env bash
# Set up .venv if needed and start the dashboard with the built-in emulator.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/bootstrap.sh runtime
exec .venv/bin/p3dx-web --demo "$@"
