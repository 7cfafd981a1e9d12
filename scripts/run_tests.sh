#!/usr/bin/env bash
# Set up .venv if missing (Python 3.11, ROS 2 Jazzy wheels from PyPI) and run the whole test suite.
# Extra arguments go to pytest (e.g. scripts/run_tests.sh test/unit -x).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$here/scripts/setup_venv.sh" test
cd "$here"
if [ "$#" -eq 0 ]; then set -- test; fi
exec "$here/.venv/bin/python" -m pytest -q "$@"
