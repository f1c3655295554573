#!/usr/bin/env bash
# Installs what vistel's commands need on a Debian machine, only when missing.
#   scripts/ensure-deps.sh [apt-package ...]
# Checks for a Rust toolchain (cargo) and installs the given Debian packages with apt-get
# (as root, or through sudo). Prints what it does; fails with a clear message otherwise.
set -euo pipefail

need_rust() {
  if command -v cargo >/dev/null 2>&1; then return 0; fi
  if [ -x "$HOME/.cargo/bin/cargo" ]; then export PATH="$HOME/.cargo/bin:$PATH"; return 0; fi
  echo "vistel: no Rust toolchain found; installing it with rustup (https://rustup.rs)" >&2
  if command -v curl >/dev/null 2>&1 && curl -sSf https://sh.rustup.rs | sh -s -- -y --profile minimal >&2; then
    export PATH="$HOME/.cargo/bin:$PATH"
  else
    echo "vistel: could not install Rust; install it from https://rustup.rs (Rust 1.95 or newer) and rerun" >&2
    exit 1
  fi
}

apt_install() {
  local missing=()
  for p in "$@"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  [ ${#missing[@]} -eq 0 ] && return 0
  echo "vistel: installing Debian packages: ${missing[*]}" >&2
  local sudo=()
  if [ "$(id -u)" != 0 ]; then
    if command -v sudo >/dev/null 2>&1; then sudo=(sudo); else
      echo "vistel: need root (or sudo) to install ${missing[*]}; run: apt-get install ${missing[*]}" >&2
      exit 1
    fi
  fi
  "${sudo[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${missing[@]}" >&2 \
    || { "${sudo[@]}" apt-get update >&2 && "${sudo[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends "${missing[@]}" >&2; }
}

need_rust
[ $# -gt 0 ] && apt_install "$@"
exit 0
