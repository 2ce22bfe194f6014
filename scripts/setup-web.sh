#!/usr/bin/env bash
# One-time machine set-up for the web side: Debian's chromium + chromedriver (headless tests),
# the npm dev dependencies (playwright-core, binaryen), the wasm32 rust target and wasm-bindgen-cli.
# Idempotent: each step runs only when its tool is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$HOME/.cargo/bin:$PATH"
log() { printf '\033[1m[setup-web]\033[0m %s\n' "$*" >&2; }

need_apt=()
command -v chromium >/dev/null 2>&1 || need_apt+=(chromium)
command -v chromedriver >/dev/null 2>&1 || need_apt+=(chromium-driver)
command -v node >/dev/null 2>&1 || need_apt+=(nodejs)
command -v npm >/dev/null 2>&1 || need_apt+=(npm)
if ((${#need_apt[@]})); then
  log "apt-get install ${need_apt[*]}"
  SUDO=""; [[ $(id -u) -eq 0 ]] || SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}"
fi

if [[ ! -x node_modules/.bin/wasm-opt || ! -d node_modules/playwright-core ]]; then
  log "npm dev dependencies"
  if [[ -f package-lock.json ]]; then npm ci --no-audit --no-fund; else npm install --no-audit --no-fund; fi
fi

if ! rustup target list --installed 2>/dev/null | grep -qx wasm32-unknown-unknown; then
  log "rustup target add wasm32-unknown-unknown"
  rustup target add wasm32-unknown-unknown
fi

WBG_VERSION=0.2.130
if ! command -v wasm-bindgen-test-runner >/dev/null 2>&1 || [[ "$(wasm-bindgen --version 2>/dev/null)" != *"$WBG_VERSION"* ]]; then
  log "cargo install wasm-bindgen-cli $WBG_VERSION"
  cargo install wasm-bindgen-cli --version "$WBG_VERSION" --locked \
    || cargo install wasm-bindgen-cli --version "$WBG_VERSION"
fi
log "ok: $(chromium --version 2>/dev/null | head -1); $(chromedriver --version 2>/dev/null | head -1); node $(node --version); $(wasm-bindgen --version)"
