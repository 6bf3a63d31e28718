#!/usr/bin/env bash
# The main job: set up the project's virtual environment and run rlcore's built-in experiment
# suite (the chapter's story in one run, on local processes and SQLite), then print where the
# results store and the report are. Extra arguments go to `rlcore experiment`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/venv.sh "dev,deep,ray"
exec .venv/bin/rlcore experiment "$@"
