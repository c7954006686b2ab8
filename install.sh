#!/bin/sh
# fgsar's install, the README's first command: the package with its test tools into the active
# Python (a virtual environment is best), and a headless browser for the report test when the
# machine has none (Debian's chromium, the one browser the project tests with; as root, or
# through sudo). Run it again at any time: what is there is kept.
set -eu
cd "$(dirname "$0")"
python=${PYTHON:-python3}
"$python" -m pip install -e '.[dev]'
for b in chromium chromium-browser google-chrome; do
    if command -v "$b" >/dev/null 2>&1; then
        echo "install.sh: browser for the report test: $(command -v "$b")"
        exit 0
    fi
done
if ! command -v apt-get >/dev/null 2>&1; then
    echo "install.sh: no Chromium or Chrome found and no apt-get: install one for the report test" \
         "(it opens the report headless); fgsar itself is installed" >&2
    exit 0
fi
sudo=""
[ "$(id -u)" -eq 0 ] || sudo="sudo"
echo "install.sh: installing Debian's chromium for the report test (${sudo:+sudo }apt-get)"
$sudo apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends chromium >/dev/null
echo "install.sh: browser for the report test: $(command -v chromium)"
