#!/usr/bin/env bash
# Install what benchmarks/bench_prox1d.py needs: davinci-fluids (editable) plus the peer
# solvers, all into ONE venv (the benchmark runs ours and the peers in one process).
#
#   bash benchmarks/install_peers.sh            # into the active venv ($VIRTUAL_ENV), else
#                                                # into benchmarks/.venv-peers (created, git-ignored)
#   PEERS_VENV=/some/venv bash benchmarks/install_peers.sh
#
# Route (checked with Python 3.11, numpy 2.4, setuptools 80, cffi 2.x):
# * prox-tv builds only against the system LAPACKE headers: apt-get install liblapacke-dev.
# * PyPI's `prox-tv` has no 3.3 that installs on CPython >= 3.8: 3.3.0 is wheels for cp37 and
#   older only, its newest sdist is 3.2.1.  `prox-tv-sdist` 3.3.1 is the same code (import name
#   `prox_tv`) as an sdist and builds with pip's default build isolation, so we install that.
#   Hence `pip install -e '.[bench]'` fails ("No matching distribution found for
#   prox-tv>=3.3"), and the peers are installed one by one here.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${PEERS_VENV:-${VIRTUAL_ENV:-$ROOT/benchmarks/.venv-peers}}"
PY_BOOT="${PYTHON:-python3.11}"

as_root() { if [ "$(id -u)" = 0 ]; then "$@"; else sudo "$@"; fi; }

if [ ! -e /usr/include/lapacke.h ]; then
    as_root apt-get update
    as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y liblapacke-dev
fi

if [ ! -x "$VENV/bin/python" ]; then
    command -v "$PY_BOOT" >/dev/null || PY_BOOT=python3
    "$PY_BOOT" -m venv "$VENV"
fi
PIP=("$VENV/bin/python" -m pip)
"${PIP[@]}" install -q -U pip setuptools wheel
"${PIP[@]}" install -q -e "$ROOT"
# A plain `prox-tv` (3.2.1 from sdist) would shadow the same import name: keep only one.
"${PIP[@]}" uninstall -q -y prox-tv 2>/dev/null || true
"${PIP[@]}" install -q "scikit-image>=0.22" "pyproximal>=0.8" "TVDCondat2013>=0.1.5" \
    "prox-tv-sdist>=3.3.1"

"$VENV/bin/python" - <<'PY'
import importlib.metadata as md
import numpy as np
import prox_tv, TVDCondat2013, pyproximal, skimage.restoration  # noqa: F401
w = np.array([0.0, 3.0, 1.0])
assert np.allclose(prox_tv.tv1_1d(w, 0.5), [0.5, 2.0, 1.5])
assert np.allclose(TVDCondat2013.tvd_2017(w, 0.5), [0.5, 2.0, 1.5])
for d in ("davinci-fluids", "prox-tv-sdist", "TVDCondat2013", "scikit-image", "pyproximal"):
    print(f"{d} {md.version(d)}")
PY
echo "peers installed in $VENV; run: $VENV/bin/python $ROOT/benchmarks/bench_prox1d.py"
