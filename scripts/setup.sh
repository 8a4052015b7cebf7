#!/usr/bin/env bash
# Set up phongref on a Debian or Ubuntu machine, doing only what is missing:
# the system GL packages (EGL and OSMesa, both Mesa llvmpipe without a GPU)
# and a virtual environment in .venv with the package and its test tools.
# Run by scripts/phongref and, with --test (which adds the headless browser
# the report tests drive), by scripts/test; safe to run again.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
apt_packages=(libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6)
[ "${1:-}" = "--test" ] && apt_packages+=(chromium fonts-dejavu-core)

missing=()
for pkg in "${apt_packages[@]}"; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "ok installed" || missing+=("$pkg")
done
if ((${#missing[@]})); then
  echo "phongref setup: installing ${missing[*]}" >&2
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -q >&2
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q --no-install-recommends "${missing[@]}" >&2
fi

python="${PYTHON:-python3}"
venv="$root/.venv"
stamp="$venv/.phongref-installed"
if [ ! -x "$venv/bin/python" ]; then
  echo "phongref setup: creating $venv" >&2
  "$python" -c 'import sys; sys.exit(sys.version_info < (3, 11))' \
    || { echo "phongref setup: Python 3.11 or newer is needed (set PYTHON=...)" >&2; exit 2; }
  "$python" -m venv "$venv" >&2 || { echo "phongref setup: cannot create a virtual environment; install python3-venv" >&2; exit 2; }
fi
if [ ! -f "$stamp" ] || [ "$root/pyproject.toml" -nt "$stamp" ]; then
  echo "phongref setup: installing the package into $venv" >&2
  "$venv/bin/python" -m pip install -q --upgrade pip >&2
  "$venv/bin/python" -m pip install -q -e "$root[test]" >&2
  touch "$stamp"
fi
