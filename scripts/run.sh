#!/usr/bin/env bash
# The main job on a fresh machine: set up, build the wasm page and serve it on 127.0.0.1
# (PORT, default 8080) with the built-in sample one click away.
# With --headless: synthesise the sample and stitch it natively instead (prints the accuracy).
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH="$HOME/.cargo/bin:$PATH"
if [[ "${1:-}" == "--headless" ]]; then
  exec cargo run --release -- demo "${2:-out/demo}"
fi
bash scripts/setup-web.sh
npm run build:web
exec env PORT="${PORT:-8080}" npm run serve
