#!/usr/bin/env bash
# Opens a `blocks view` page in a real browser (Debian's headless Chromium) and takes a
# screenshot, to see what a reader sees. Installs chromium when missing (apt).
# Usage: tools/view_screenshot.sh DIR [OUT.png]   (DIR holds index.html; default OUT: DIR/index.png)
set -euo pipefail
DIR="$1"
OUT="${2:-$DIR/index.png}"
[ -f "$DIR/index.html" ] || { echo "error: $DIR/index.html not found (run blocks view $DIR first)" >&2; exit 2; }
if ! command -v chromium >/dev/null; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y chromium
fi
PAGE="file://$(cd "$DIR" && pwd)/index.html"
TMP="$OUT.tmp.$$.png"
chromium --headless --no-sandbox --disable-gpu --hide-scrollbars --window-size=1280,1400 \
  --screenshot="$TMP" "$PAGE" > /dev/null 2>&1
mv "$TMP" "$OUT"
echo "wrote $OUT"
