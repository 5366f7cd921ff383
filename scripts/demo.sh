#!/usr/bin/env bash
# Quick start, step 1: install the dependencies, configure and build the `loopbound` tool
# (preset `default`, Release, build/default), and run the main job on the bundled demo mesh:
# adaptive refinement to a certified 0.1% of the bounding-box diagonal, with statistics, and a
# rendered picture of the result coloured by refinement level.
# Writes out/demo_refined.obj, out/demo_stats.json and out/demo.png.
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/setup.sh
cmake --preset default
cmake --build --preset default --target loopbound_cli
mkdir -p out
loopbound=build/default/tools/loopbound/loopbound
"$loopbound" info data/demo.obj
"$loopbound" refine data/demo.obj -o out/demo_refined.obj --eps 0.1% --stats out/demo_stats.json
"$loopbound" render data/demo.obj -o out/demo.png --eps 0.1% --wireframe --color level
