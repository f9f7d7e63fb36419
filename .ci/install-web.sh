#!/usr/bin/env bash
# Installs what the browser tests need: Debian's chromium and firefox-esr, and the npm packages of
# the UI (uPlot, playwright-core for chromium, puppeteer-core for Firefox) from
# assets/web/package-lock.json; no browser is downloaded. Idempotent: quick when present.
set -euo pipefail
cd "$(dirname "$0")/.."
SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
missing=()
for pkg in chromium firefox-esr; do
  if dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
    echo "install-web: $pkg present" >&2
  else
    missing+=("$pkg")
  fi
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "install-web: installing ${missing[*]}" >&2
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" fonts-dejavu-core
fi
if ! command -v npm >/dev/null 2>&1; then
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends nodejs npm
fi
# npm ci from the lock file, unless node_modules was installed from this very lock file.
cd assets/web
if [ -f node_modules/.package-lock.json ] && [ node_modules/.package-lock.json -nt package-lock.json ] \
   && [ -f node_modules/uplot/dist/uPlot.iife.min.js ] && [ -f node_modules/playwright-core/package.json ] \
   && [ -f node_modules/puppeteer-core/package.json ]; then
  echo "install-web: assets/web/node_modules up to date" >&2
else
  echo "install-web: npm ci in assets/web" >&2
  PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 PUPPETEER_SKIP_DOWNLOAD=1 npm ci --no-audit --no-fund --loglevel=error
fi
