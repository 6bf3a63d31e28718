#!/usr/bin/env bash
# Create or extend the project's virtual environment in .venv from the project's own files.
# Usage: bash scripts/venv.sh EXTRAS    e.g. "core" (the main job), "dev,deep,ray,play" (tests)
# Versions are pinned by constraints.txt. The environment is created once; asking for more
# extras later adds them to the same environment (pip installs only what is missing), and a
# change of pyproject.toml or constraints.txt re-resolves it. Every step says what it does.
set -euo pipefail
cd "$(dirname "$0")/.."
python="${PYTHON:-python3}"
stamp=".venv/.rlcore-stamp"
hash="$(cat pyproject.toml constraints.txt | sha256sum | cut -c1-16)"

describe() {
  case "$1" in
    core) echo "rlcore and its core dependencies: numpy, scipy, gymnasium, numba, matplotlib (about 550 MB)" ;;
    deep) echo "PyTorch, CPU build (about 750 MB), for DQN, fitted Q and the MLP policy" ;;
    ray) echo "Ray (about 250 MB), for --backend ray" ;;
    dev) echo "the test tools: pytest, hypothesis, ruff, mypy, import-linter, tensorboard" ;;
    play) echo "pygame, for rlcore play's rendered frames" ;;
    docs) echo "MkDocs, mkdocs-material and mkdocstrings, for the documentation site" ;;
    bench) echo "the peer libraries of the benchmarks: pymdptoolbox, MABWiser, Stable-Baselines3" ;;
    *) echo "the extra '$1'" ;;
  esac
}

# pip, with a line every 8 s while it works (a large wheel takes a while to unpack silently)
pip_install() {
  local start=$SECONDS
  PYTHONWARNINGS=ignore .venv/bin/python -m pip install --disable-pip-version-check \
    --progress-bar off -c constraints.txt "$@" 2>&1 \
    | grep --line-buffered -v -e '^WARNING: Location' -e 'BuildBackendWarning' &
  local pid=$! last=$SECONDS
  while kill -0 "$pid" 2>/dev/null; do
    sleep 1
    if (( SECONDS - last >= 8 )) && kill -0 "$pid" 2>/dev/null; then
      echo "  ... still installing ($((SECONDS - start)) s)"
      last=$SECONDS
    fi
  done
  wait "$pid"
}

installed=""
if [ -x .venv/bin/python ] && [ -f "$stamp" ] && [ "$(head -n 1 "$stamp")" = "$hash" ]; then
  installed="$(tail -n +2 "$stamp")"
fi
wanted=()
IFS=',' read -r -a requested <<< "${1:-core}"
for extra in "${requested[@]}"; do
  [ -n "$extra" ] && [ "$extra" != core ] && wanted+=("$extra")
done
missing=()
for extra in "${wanted[@]+"${wanted[@]}"}"; do
  grep -qx "$extra" <<< "$installed" || missing+=("$extra")
done
if grep -qx core <<< "$installed" && [ ${#missing[@]} -eq 0 ]; then
  exit 0  # everything asked for is there
fi

if [ ! -x .venv/bin/python ]; then
  echo "setting up .venv: a virtual environment of $("$python" --version 2>&1)" >&2
  "$python" -m venv .venv
  pip_major=$(.venv/bin/python -m pip --version | cut -d' ' -f2 | cut -d. -f1)
  if [ "$pip_major" -lt 23 ]; then
    echo "upgrading the environment's pip (it is older than 23)" >&2
    .venv/bin/python -m pip install --quiet --disable-pip-version-check --upgrade "pip>=23"
  fi
fi
keep=()
if ! grep -qx core <<< "$installed"; then
  echo "installing $(describe core)" >&2
  # extras installed before a change of pyproject.toml or constraints.txt are kept
  [ -f "$stamp" ] && while read -r extra; do
    [ -n "$extra" ] && [ "$extra" != core ] && keep+=("$extra")
  done < <(tail -n +2 "$stamp")
else
  while read -r extra; do
    [ -n "$extra" ] && [ "$extra" != core ] && keep+=("$extra")
  done <<< "$installed"
fi
for extra in "${missing[@]+"${missing[@]}"}"; do
  echo "adding rlcore[$extra]: $(describe "$extra")" >&2
done
all=$(printf '%s\n' "${keep[@]+"${keep[@]}"}" "${missing[@]+"${missing[@]}"}" | sort -u | grep -v '^$' || true)
spec="."
[ -n "$all" ] && spec=".[$(paste -sd, <<< "$all")]"
pip_install -e "$spec" >&2
{ echo "$hash"; echo core; [ -n "$all" ] && echo "$all"; } > "$stamp"
echo "environment ready: .venv ($(du -sh .venv | cut -f1))" >&2
