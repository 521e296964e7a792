#!/usr/bin/env bash
# Installs what the build needs when it is missing: the OpenCV development files with the
# contrib modules (ArUco), clang and libclang for the opencv crate's binding generator, and
# pkg-config. Debian/Ubuntu; runs apt-get as root or through sudo. Idempotent and quiet when
# everything is there.
set -euo pipefail

packages=(libopencv-dev libopencv-contrib-dev clang libclang-dev pkg-config)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if ((${#missing[@]})); then
  echo "setup: installing ${missing[*]}" >&2
  if [ "$(id -u)" -eq 0 ]; then sudo=(); else sudo=(sudo); fi
  export DEBIAN_FRONTEND=noninteractive
  "${sudo[@]}" apt-get update -qq
  "${sudo[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

if ! command -v cargo >/dev/null 2>&1; then
  echo "setup: cargo not found; install Rust (https://rustup.rs) and run this again" >&2
  exit 1
fi
