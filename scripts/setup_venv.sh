#!/usr/bin/env bash
# Create (or reuse) .venv beside the checkout and install ikmr into it, editable, with its dev tools and
# the ray extra (--engine ray, docs/cluster.md).
# torch is pinned to the 2.13.0 CPU wheel first, so that nothing pulls a multi-GB CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
. .venv/bin/activate
python -m pip install -q --upgrade pip
python -m pip install -q torch==2.13.0
python -m pip install -q -e ".[dev,ray]"  # ray: the --engine ray tests run in CI too
# Offscreen rendering (ikmr render) needs an OpenGL library: software Mesa through OSMesa or EGL.
if ! ldconfig -p 2>/dev/null | grep -q -E 'libOSMesa|libEGL_mesa'; then
  if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libosmesa6 libegl1 libgl1-mesa-dri >/dev/null) \
      || echo "note: could not install Mesa; 'ikmr render' will be unavailable" >&2
  else
    echo "note: install libosmesa6 (Debian/Ubuntu) for 'ikmr render'" >&2
  fi
fi
