#!/usr/bin/env bash
# Run the test suite in the project's own virtual environment (created on first use, or the
# main job's, extended with the test tools and the optional extras the tests exercise).
# Extra arguments go to pytest, e.g. `bash scripts/test.sh -m slow` for the large-budget tests.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/venv.sh "dev,deep,ray,play,docs"
exec .venv/bin/python -m pytest "$@"
