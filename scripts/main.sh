#!/usr/bin/env bash
# The main job: set up the project's virtual environment and run rlcore's built-in experiment
# suite (the chapter's story in one run, on local processes and SQLite), then print where the
# results store and the report are. Extra arguments go to `rlcore experiment` (a file of your
# own, --out, --backend, ...). Only the core dependencies are installed; an experiment that
# needs torch (a deep learner) or Ray (--backend ray) gets that extra added first, with a line
# saying why.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/venv.sh core
extras="$(.venv/bin/python -m rlcore.experiments.extras "$@")"
if [ -n "$extras" ]; then
  bash scripts/venv.sh "$extras"
fi
exec .venv/bin/rlcore experiment "$@"
