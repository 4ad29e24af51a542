#!/usr/bin/env bash
# README command 2: set up (idempotent) and run every test: firmware host tests (ctest) and pytest.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
./scripts/setup.sh
if [ -f firmware/CMakeLists.txt ]; then
  ./scripts/build-firmware-host.sh
  ctest --test-dir build/firmware-host --output-on-failure
fi
exec .venv/bin/python -m pytest -q -p no:cacheprovider "$@"
