#!/bin/bash
# Builds the Recast & Detour side-by-side driver from a recastnavigation checkout that is
# not part of this project:  tools/recast-peer/build.sh RECAST_CHECKOUT OUT_BINARY
set -euo pipefail
rn=${1:?usage: build.sh RECAST_CHECKOUT OUT_BINARY}
out=${2:?usage: build.sh RECAST_CHECKOUT OUT_BINARY}
here=$(dirname "$0")
g++ -O3 -DNDEBUG -std=c++17 -I"$rn/Recast/Include" -I"$rn/Detour/Include" \
    "$here/driver.cpp" "$rn"/Recast/Source/*.cpp "$rn"/Detour/Source/*.cpp -o "$out"
