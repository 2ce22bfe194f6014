#!/usr/bin/env bash
# The web side's tests; exits non-zero on the first failure.
#   0. the native reference the wasm tests compare with (tests/wasm_parity_native.rs)
#   1. wasm-bindgen-test in Node           (tests/wasm_node.rs)
#   2. wasm-bindgen-test in headless Chromium via chromedriver + webdriver.json (tests/wasm_browser.rs)
#   3. the end-to-end tests (tests/e2e/): the page in headless Chromium with playwright-core
#      (online, offline, on a phone-sized screen), the page's modules, and the Node library and
#      CLI (js/) against the native CLI
# Needs the tools from scripts/setup-web.sh; builds pkg/ (npm run build) when it is missing.
# Honours CARGO_TARGET_DIR. Set SKIP_WASM_TESTS=1 or SKIP_E2E=1 to run only one half.
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$HOME/.cargo/bin:$PATH"
log() { printf '\033[1m[test-web]\033[0m %s\n' "$*" >&2; }

for tool in wasm-bindgen-test-runner chromedriver chromium node; do
  command -v "$tool" >/dev/null 2>&1 || { echo "test-web: '$tool' is missing; run: bash scripts/setup-web.sh" >&2; exit 1; }
done
[[ -d node_modules/playwright-core ]] || { echo "test-web: npm packages missing; run: bash scripts/setup-web.sh" >&2; exit 1; }

export CARGO_TARGET_WASM32_UNKNOWN_UNKNOWN_RUNNER=wasm-bindgen-test-runner
export WASM_BINDGEN_TEST_TIMEOUT=${WASM_BINDGEN_TEST_TIMEOUT:-600}

if [[ -z "${SKIP_WASM_TESTS:-}" ]]; then
  log "native reference for the wasm/native agreement check"
  SPHEREMOSAIC_WRITE_PARITY=1 cargo test --release --test wasm_parity_native

  log "wasm-bindgen-test in Node"
  cargo test --target wasm32-unknown-unknown --test wasm_node

  log "wasm-bindgen-test in headless Chromium (chromedriver, webdriver.json)"
  CHROMEDRIVER=$(command -v chromedriver) cargo test --target wasm32-unknown-unknown --test wasm_browser
fi

if [[ -z "${SKIP_E2E:-}" ]]; then
  if [[ ! -f pkg/spheremosaic_bg.wasm || ! -f pkg/spheremosaic.js ]]; then
    log "pkg/ missing: npm run build:web"
    npm run build:web
  fi
  if [[ ! -f pkg-node/spheremosaic_bg.wasm || ! -f pkg-node/spheremosaic.js ]]; then
    log "pkg-node/ missing: npm run build:node"
    npm run build:node
  fi
  log "end-to-end tests: the page (playwright-core, /usr/bin/chromium), the Node library and CLI"
  node --test --test-reporter=spec tests/e2e/
fi
log "all web tests passed"
