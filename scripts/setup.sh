#!/usr/bin/env bash
# Installs the Debian packages loopbound builds against (Debian 12 bookworm; any apt-based
# distribution with the same package names and versions).
# Non-interactive and idempotent: packages that are already installed are skipped, and when
# all are present apt-get is not run at all. Needs root (uses sudo when not root).
set -euo pipefail

packages=(
  build-essential cmake ninja-build
  libopenmesh-dev libglm-dev libembree-dev libosd-dev libtinygltf-dev libtbb-dev
  libcli11-dev nlohmann-json3-dev libstb-dev libgtest-dev libbenchmark-dev
)

missing=()
for package in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$package" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$package")
  fi
done

if ((${#missing[@]} == 0)); then
  echo "setup.sh: all ${#packages[@]} packages are installed"
  exit 0
fi

as_root=()
if [[ "$(id -u)" -ne 0 ]]; then
  command -v sudo >/dev/null || { echo "setup.sh: run as root (or install sudo)" >&2; exit 1; }
  as_root=(sudo)
fi

echo "setup.sh: installing ${missing[*]}"
"${as_root[@]}" env DEBIAN_FRONTEND=noninteractive apt-get update
"${as_root[@]}" env DEBIAN_FRONTEND=noninteractive \
  apt-get install -y --no-install-recommends "${missing[@]}"
