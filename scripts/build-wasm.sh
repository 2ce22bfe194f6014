#!/usr/bin/env bash
# Builds pkg/ (the wasm module + its JS glue) for the web page, and with --node pkg-node/: the same
# module with the native PNG/JPEG codecs compiled in (cargo feature wasm-codec), for the JS
# library and CLI in Node (js/node.mjs, js/cli.mjs).
#   1. rustup target wasm32-unknown-unknown, wasm-bindgen-cli (pinned to Cargo.toml's wasm-bindgen),
#      npm packages (binaryen's wasm-opt) — each installed only if missing;
#   2. cargo build --release --target wasm32-unknown-unknown --lib  (SIMD128 via .cargo/config.toml);
#   3. wasm-bindgen --target web --out-dir pkg (or pkg-node);
#   4. wasm-opt -O3 (npm binaryen; Debian's is too old for this output);
#   5. (the page only) pkg/precache.js: the service worker's file list and version, a hash of
#      every file it caches (scripts/precache.mjs), so a new build is a new version.
# Honours CARGO_TARGET_DIR. Prints the .wasm sizes (raw and gzip).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
WBG_VERSION=0.2.130
export PATH="$HOME/.cargo/bin:$PATH"

log() { printf '\033[1m[build-wasm]\033[0m %s\n' "$*" >&2; }

# The default features are the native ones (rayon, the CLI and its codecs): left out here.
OUT=pkg
FEATURES=(--no-default-features)
if [[ "${1:-}" == "--node" ]]; then
  OUT=pkg-node
  FEATURES=(--no-default-features --features wasm-codec)
fi

if ! rustup target list --installed 2>/dev/null | grep -qx wasm32-unknown-unknown; then
  log "adding rust target wasm32-unknown-unknown"
  rustup target add wasm32-unknown-unknown
fi

if ! command -v wasm-bindgen >/dev/null 2>&1 || [[ "$(wasm-bindgen --version 2>/dev/null)" != *"$WBG_VERSION"* ]]; then
  log "installing wasm-bindgen-cli $WBG_VERSION (a few minutes, once)"
  cargo install wasm-bindgen-cli --version "$WBG_VERSION" --locked \
    || cargo install wasm-bindgen-cli --version "$WBG_VERSION"
fi

if [[ ! -x node_modules/.bin/wasm-opt ]]; then
  log "installing npm dev dependencies (binaryen, playwright-core)"
  if [[ -f package-lock.json ]]; then npm ci --no-audit --no-fund; else npm install --no-audit --no-fund; fi
fi

TARGET_DIR=${CARGO_TARGET_DIR:-$ROOT/target}
log "cargo build --release --target wasm32-unknown-unknown --lib ${FEATURES[*]:-}"
cargo build --release --target wasm32-unknown-unknown --lib "${FEATURES[@]}"
RAW="$TARGET_DIR/wasm32-unknown-unknown/release/spheremosaic.wasm"
[[ -f "$RAW" ]] || { echo "build-wasm: $RAW not found" >&2; exit 1; }

WASM=$OUT/spheremosaic_bg.wasm
# wasm-bindgen and wasm-opt -O3 take most of a minute; their output depends only on the raw module,
# the tools' versions and this script, so an unchanged input keeps the finished $OUT/ (a second
# `bash scripts/run.sh` serves in seconds).
STAMP=$OUT/.build-stamp
want=$( { sha256sum "$RAW" "$0" | cut -d' ' -f1; wasm-bindgen --version; node_modules/.bin/wasm-opt --version; } | sha256sum | cut -d' ' -f1)
if [[ -f "$STAMP" && "$(cat "$STAMP")" == "$want" && -f "$WASM" && -f "$OUT/spheremosaic.js" ]]; then
  log "$OUT/ is up to date with the module (wasm-bindgen and wasm-opt skipped)"
else
  log "wasm-bindgen --target web --out-dir $OUT"
  rm -rf "$OUT"
  wasm-bindgen --target web --out-dir "$OUT" "$RAW"

  log "wasm-opt -O3 (binaryen $(node_modules/.bin/wasm-opt --version | awk '{print $3}'))"
  node_modules/.bin/wasm-opt -O3 \
    --enable-simd --enable-bulk-memory --enable-nontrapping-float-to-int \
    --enable-sign-ext --enable-mutable-globals --enable-multivalue --enable-reference-types \
    "$WASM" -o "$WASM.opt"
  mv "$WASM.opt" "$WASM"
  echo "$want" > "$STAMP"
fi

raw=$(stat -c %s "$WASM")
gz=$(gzip -9 -c "$WASM" | wc -c)
if [[ "$OUT" == pkg ]]; then
  node scripts/precache.mjs --write pkg/precache.js
fi
log "$OUT/ ready: $WASM $((raw / 1024)) KiB, gzip -9 $((gz / 1024)) KiB"
