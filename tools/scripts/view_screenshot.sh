#!/usr/bin/env bash
# A screenshot of a folder's results viewer as a reader sees it: headless Chromium driven by
# Selenium (Debian's chromium, chromium-driver, python3-selenium; tools/scripts/setup.sh installs them)
# opens DIR/index.html (written by `blocks view DIR` first when missing) and waits for its images.
# Usage: tools/scripts/view_screenshot.sh DIR [OUT.png]   (default OUT: DIR/index.png)
set -euo pipefail
cd "$(dirname "$0")/../.."
DIR="$1"
OUT="${2:-$DIR/index.png}"
BLOCKS="${BLOCKS:-./build/tools/blocks}"
[ -f "$DIR/index.html" ] || "$BLOCKS" view "$DIR"
/usr/bin/python3 tests/tools/media/view_browser_test.py "$BLOCKS" --screenshot "$DIR" "$OUT"
