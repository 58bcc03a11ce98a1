#!/usr/bin/env bash
# Idempotent set-up of a Debian 12 machine for vofdem: solver packages, off-screen rendering, a virtual env;
# `setup.sh test` also what the test suite needs (a headless browser for the report's page, a local Slurm, the
# documentation and notebook tools). Quiet and fast when everything is already there.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
packages=(openfoam liggghts libliggghts3 libliggghts-dev openmpi-bin libopenmpi-dev g++
          libegl1 libegl-mesa0 libgl1-mesa-dri libgl1 python3-venv)
extras=""
if [ "${1:-}" = "test" ]; then
  packages+=(slurm-wlm munge chromium)
  extras="[test]"
fi

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  sudo=""; [ "$(id -u)" -eq 0 ] || sudo="sudo"
  echo "vofdem setup: installing ${missing[*]}" >&2
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${missing[@]}" >&2
fi

venv="$here/.venv"
stamp="$venv/.vofdem-stamp"
want="$(sha256sum "$here/pyproject.toml" | cut -c1-16)$extras"
# The test set-up covers the plain one: a venv built for the tests serves `./vofdem` as it is.
have="$(cat "$stamp" 2>/dev/null || true)"
if [ ! -x "$venv/bin/vofdem" ] || { [ "$have" != "$want" ] && [ "$have" != "${want%\[test\]}[test]" ]; }; then
  echo "vofdem setup: building $venv" >&2
  [ -x "$venv/bin/python" ] || python3 -m venv "$venv"
  # The build's own chatter (setuptools lists the shipped cases' folders as would-be packages) goes to a
  # log, shown only when the install fails.
  log="$venv/install.log"
  # uv resolves and installs the dependencies in a few seconds where pip took half a minute, most of a set-up
  # whose solvers are already installed; --native-tls: the machine's certificates, as pip uses.
  if ! { "$venv/bin/pip" install -q uv &&
         "$venv/bin/uv" pip install -q --native-tls --python "$venv/bin/python" -e "$here$extras"; } >"$log" 2>&1; then
    echo "vofdem setup: installing the Python packages failed; the end of $log:" >&2
    tail -n 40 "$log" >&2
    exit 1
  fi
  echo "$want" > "$stamp"
fi
# The C++ shim behind the DEM force coupling (fix external pf/callback); a no-op once built.
"$venv/bin/python" -m orchestrator.dem.native >/dev/null
