#!/usr/bin/env bash
# Everything a fresh machine needs, idempotent: the web toolchain (wasm32 target, wasm-bindgen-cli,
# chromium + chromedriver, npm packages) and the external tools the interop tests drive
# (exiftool, Hugin's nona).
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$HOME/.cargo/bin:$PATH"
need_apt=()
command -v exiftool >/dev/null 2>&1 || need_apt+=(libimage-exiftool-perl)
command -v nona >/dev/null 2>&1 || need_apt+=(hugin-tools)
if ((${#need_apt[@]})); then
  SUDO=""; [[ $(id -u) -eq 0 ]] || SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${need_apt[@]}"
fi
bash scripts/setup-web.sh
