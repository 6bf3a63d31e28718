#!/usr/bin/env bash
# Build the documentation site (docs/ and the API reference generated from the docstrings)
# into site/, warnings as errors, in the project's own virtual environment.
# Extra arguments go to `mkdocs build`, e.g. `bash scripts/docs.sh --site-dir /tmp/site`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/venv.sh "docs"
if [ ! -x .venv/bin/mkdocs ]; then
  echo "docs: mkdocs is not in .venv; install the docs extra:" \
    ".venv/bin/python -m pip install -c constraints.txt -e '.[docs]'" >&2
  exit 1
fi
echo "docs: building the site into site/ (mkdocs build --strict)..." >&2
# NO_MKDOCS_2_WARNING: Material's banner about MkDocs 2.0, printed on every build otherwise.
NO_MKDOCS_2_WARNING=1 exec .venv/bin/mkdocs build --strict --site-dir site "$@"
