#!/usr/bin/env bash
# Headless Chromium for tests/test_viewer_browser.py (the Rerun web viewer rendered in a real
# browser; skipped without it). Debian 12, as root; idempotent: does nothing once installed.
# fonts-dejavu-core: the viewer draws with its own fonts, but its HTML loading/crash screens
# use the system's, and chromium depends on no font package.
set -euo pipefail
export DEBIAN_FRONTEND=noninteractive
PKGS=(chromium fonts-dejavu-core)
missing=()
for p in "${PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
if [ "$(id -u)" != 0 ]; then
  echo "install-browser.sh: ${missing[*]} missing; run as root" >&2
  exit 1
fi
apt-get install -y -q --no-install-recommends "${missing[@]}" \
  || { apt-get update -q && apt-get install -y -q --no-install-recommends "${missing[@]}"; }
