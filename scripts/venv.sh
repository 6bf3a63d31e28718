#!/usr/bin/env bash
# Create (or refresh) the project's virtual environment in .venv from the project's own files.
# Usage: bash scripts/venv.sh EXTRAS   (e.g. "dev,deep")
# Versions are pinned by constraints.txt; the venv is rebuilt only when pyproject.toml,
# constraints.txt or the extras change.
set -euo pipefail
cd "$(dirname "$0")/.."
extras="${1:-dev}"
python="${PYTHON:-python3}"
stamp=".venv/.rlcore-stamp"
want="$(cat pyproject.toml constraints.txt | sha256sum | cut -c1-16) $extras"
if [ -x .venv/bin/python ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0
fi
echo "setting up .venv with rlcore[$extras] (pinned by constraints.txt)..." >&2
"$python" -m venv .venv
.venv/bin/python -m pip install --quiet --disable-pip-version-check --upgrade "pip>=23"
.venv/bin/python -m pip install --quiet --disable-pip-version-check -c constraints.txt -e ".[$extras]"
echo "$want" > "$stamp"
