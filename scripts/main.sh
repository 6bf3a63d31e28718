#!/usr/bin/env bash
# The main job: set up the project's virtual environment and run rlcore's built-in suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/venv.sh "dev,deep,ray"
for env_id in rlcore/Hallway-v0 FrozenLake-v1 "FrozenLake-v1 --env-kwarg map_name=8x8" CliffWalking-v1; do
  # shellcheck disable=SC2086
  .venv/bin/rlcore solve $env_id
  echo
done
