#!/usr/bin/env bash
# The whole test suite (the README's test command; .ci/run calls it):
# set-up, formatting and lints, native unit + integration tests, the wasm build, wasm-bindgen tests
# in Node and headless Chromium, and the end-to-end test of the page.
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$HOME/.cargo/bin:$PATH"
log() { printf '\033[1m[test]\033[0m %s\n' "$*" >&2; }

bash scripts/setup.sh
log "cargo fmt --check"
cargo fmt --all -- --check
log "cargo clippy (native, wasm32, wasm32 with the Node build's codecs)"
cargo clippy --all-targets -- -D warnings
cargo clippy --target wasm32-unknown-unknown --lib -- -D warnings
cargo clippy --target wasm32-unknown-unknown --lib --no-default-features --features wasm-codec -- -D warnings
log "native tests"
SPHEREMOSAIC_REQUIRE_TOOLS=1 cargo test --release
log "wasm builds (the page's pkg/, Node's pkg-node/)"
npm run build
log "web tests"
bash scripts/test-web.sh
log "all tests passed"
