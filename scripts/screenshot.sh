#!/bin/sh
# Screenshots of every tab of the default pipeline's Rerun recording, rendered without a
# display, each checked for being a readable figure (not blank, not an error screen).
#
#   scripts/screenshot.sh                  run the default pipeline, screenshot every tab of
#                                          its pipeline.rrd into docs/screenshots/<tab>.png
#   scripts/screenshot.sh RUN.rrd [DIR [PREFIX]]
#                                          screenshot an existing recording (a live run's, say)
#
# Needs Mesa's software Vulkan (Debian package mesa-vulkan-drivers; installed here with
# apt-get if missing) and the project's .venv (`make setup`). The window is 1280x800 logical
# points; see scripts/screenshot.py for how the pictures are taken and checked. Exits 1 if a
# tab fails the check.
set -eu
cd "$(dirname "$0")/.."
PY=.venv/bin/python
[ -x "$PY" ] || { echo "no .venv: run 'make setup' first" >&2; exit 2; }

if ! dpkg -s mesa-vulkan-drivers >/dev/null 2>&1; then
    echo "installing mesa-vulkan-drivers (software Vulkan for a headless viewer)" >&2
    SUDO=""; [ "$(id -u)" -eq 0 ] || SUDO=sudo
    $SUDO apt-get update -qq && $SUDO apt-get install -y -qq mesa-vulkan-drivers
fi

DIR=${2:-docs/screenshots}
PREFIX=${3:-}
if [ $# -ge 1 ]; then
    RRD=$1
else
    RUN=$(mktemp -d /tmp/imuflow-screenshot.XXXXXX)
    trap 'rm -rf "$RUN"' EXIT
    .venv/bin/imuflow run pipeline.yaml --out "$RUN/run" --quiet
    RRD=$RUN/run/pipeline.rrd
fi
"$PY" scripts/screenshot.py "$RRD" "$DIR" --size 1280x800 --prefix "$PREFIX" --small
