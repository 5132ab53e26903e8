#!/usr/bin/env bash
# Debian's chromium and chromedriver for the web page's test (tests/test_service_web.py),
# from the machine's own apt sources; nothing is downloaded from elsewhere. Skipped where
# both are installed already. Needs root (CI runs as root), or sudo.
set -euo pipefail
if [ -x /usr/bin/chromium ] && [ -x /usr/bin/chromedriver ]; then
    exit 0
fi
if ! command -v apt-get >/dev/null; then
    echo "install_browser.sh: no apt-get here; install chromium and its chromedriver, or the browser test is skipped" >&2
    exit 0
fi
SUDO=""
if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null; then SUDO="sudo"; else
        echo "install_browser.sh: not root and no sudo; the browser test is skipped" >&2
        exit 0
    fi
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends chromium chromium-driver fonts-dejavu-core >/dev/null
