#!/usr/bin/env bash
# The README's first command timed from a fresh venv: `pip install REPO` into a new venv, then
# the first `lvs servo` (every numba kernel compiled, the cache empty) and the second (the
# kernels loaded from the cache), each with its wall time, CPU time (user + sys) and the load
# average. Usage: benchmarks/first_run.sh [REPO]  (default: this checkout).
#
# numba caches a kernel of an installed package in the __pycache__ beside its module (here the
# venv's site-packages, empty after pip install), or in NUMBA_CACHE_DIR when that is set, or in
# the user's cache folder when site-packages is not writable: NUMBA_CACHE_DIR is unset here and
# every .nbi/.nbc file of the installed package removed, so the first run compiles everything.
set -euo pipefail
repo=$(cd "${1:-$(dirname "$0")/..}" && pwd)
tmp=$(mktemp -d /tmp/first_run.XXXXXX)
python3 -m venv "$tmp/venv"
# shellcheck disable=SC1091
. "$tmp/venv/bin/activate"
pip install -q "$repo"
unset NUMBA_CACHE_DIR
site=$(cd "$tmp" && python -c "import lvs, os; print(os.path.dirname(lvs.__file__))")
find "$site" \( -name '*.nbi' -o -name '*.nbc' \) -delete
cd "$tmp"
for run in first second; do
  echo "$run lvs servo: load average $(cut -d' ' -f1-3 /proc/loadavg)"
  /usr/bin/time -f "$run lvs servo: %e s wall, %U s user + %S s sys CPU" lvs servo --out "$tmp/out-$run" >/dev/null
done
echo "numba cache files: $(find "$site" -name '*.nbi' | wc -l) index files under $site"
rm -rf "$tmp"
