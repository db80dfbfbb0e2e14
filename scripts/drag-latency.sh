#!/usr/bin/env bash
# Drags the truck of the demo factory onto the dock with a real pointer (xdotool) in an
# Xvfb display and prints the editor's latency log lines.
#
#   scripts/drag-latency.sh [PAUSE_S] [STEPS] [STEP_S]
#
# PAUSE_S: how long the pointer rests on the dock before the button is let go (default 0);
# STEPS pointer moves STEP_S seconds apart (default 10, 0.15). Prints every "on screen" line:
# during the drag, those of the local updates (each counted from the move it shows).
# Needs Xvfb, xdotool and a release build (cargo build --release).
set -euo pipefail
cd "$(dirname "$0")/.."
pause=${1:-0}
steps=${2:-10}
step_s=${3:-0.15}
bin=target/release/driveway
work=$(mktemp -d)
trap 'kill "${app:-}" "${xvfb:-}" 2>/dev/null || true; rm -rf "$work"' EXIT
"$bin" factory --out "$work/away" --truck-away > /dev/null
display=:$((70 + RANDOM % 20))
Xvfb "$display" -screen 0 1600x900x24 > /dev/null 2>&1 &
xvfb=$!
sleep 1
DISPLAY=$display "$bin" edit "$work/away/factory.toml" > "$work/log" 2>&1 &
app=$!
for _ in $(seq 120); do
    grep -q "replanned generation 1" "$work/log" && break
    sleep 0.5
done
# Let every pipeline compile, as a planner looking at the view would.
sleep 6
# The parked truck's cab, and the dock, in the editor's starting view (window pixels).
x0=1308 y0=396 x1=1212 y1=462
DISPLAY=$display xdotool mousemove $x0 $y0
sleep 0.5
DISPLAY=$display xdotool mousedown 1
sleep 0.3
for s in $(seq 1 "$steps"); do
    DISPLAY=$display xdotool mousemove $((x0 + (x1 - x0) * s / steps)) $((y0 + (y1 - y0) * s / steps))
    sleep "$step_s"
done
sleep "$pause"
DISPLAY=$display xdotool mouseup 1
sleep 3
sed 's/\x1b\[[0-9;]*m//g' "$work/log" | grep -E "replanned generation|on screen|local update" | sed 's/.*INFO[^:]*: //'
