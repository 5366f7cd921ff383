#!/usr/bin/env bash
# Quick start, step 1: install the dependencies, configure and build the `loopbound` tool
# (preset `default`, Release, build/default), and run the main job on the bundled demo mesh.
# Writes out/demo_uniform.obj.
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/setup.sh
cmake --preset default
cmake --build --preset default --target loopbound_cli
mkdir -p out
build/default/tools/loopbound/loopbound info data/demo.obj
build/default/tools/loopbound/loopbound uniform data/demo.obj -o out/demo_uniform.obj --levels 3
