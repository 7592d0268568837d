#!/usr/bin/env bash
# Headless Chromium for tests/test_browser_replay.py (Debian's package; the test skips without it).
set -euo pipefail
SUDO=""
if [ "$(id -u)" != 0 ] && command -v sudo >/dev/null; then SUDO="sudo -n"; fi
command -v chromium >/dev/null || ($SUDO apt-get update && $SUDO apt-get install -y chromium)
