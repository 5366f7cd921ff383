#!/usr/bin/env bash
# Instructions of one adaptive refinement, the figure the README's instruction counts use:
# callgrind, one thread, collecting exactly the call AdaptiveRefiner::refine(options) that
# the tool makes (building the refiner, reading and writing are left out). Not the
# two-argument refine: callgrind toggles on every entry to a matching function, and since
# session 5 it sees that one entered a second time inside itself (its cold part or the retry
# lambda), which switches collection off again: it reported about 1,600 instructions. Wall-clock time on the shared
# development VM varies by up to 30% between runs of one binary; this count does not.
#
#   scripts/instructions.sh MESH EPS [more refine options]   e.g.
#   scripts/instructions.sh ../shared/data/koala_600.obj 0.1% --lookahead 2
#
# Needs valgrind (apt-get install valgrind; not a build dependency) and a built tool in
# build/default (or LOOPBOUND=/path/to/loopbound). Note: callgrind counts rep movsb/stosb
# per iteration, so large memcpy/memset look far costlier than they are.
set -euo pipefail
if [[ $# -lt 2 ]]; then
  echo "usage: $0 MESH EPS [refine options]" >&2
  exit 2
fi
mesh=$1 eps=$2
shift 2
tool=${LOOPBOUND:-$(dirname "$0")/../build/default/tools/loopbound/loopbound}
command -v valgrind > /dev/null || { echo "$0: valgrind is not installed (apt-get install valgrind)" >&2; exit 2; }
[[ -x $tool ]] || { echo "$0: no loopbound executable at $tool (build first, or set LOOPBOUND)" >&2; exit 2; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
signature='loopbound::refine::AdaptiveRefiner::refine(loopbound::refine::RefineOptions const&) const'
valgrind --tool=callgrind --callgrind-out-file="$work/out" --toggle-collect="$signature" \
  "$tool" refine "$mesh" -o "$work/refined.obj" --eps "$eps" --threads 1 --stats "$work/stats.json" "$@" \
  > "$work/log" 2>&1 || { cat "$work/log" >&2; exit 1; }
instructions=$(sed -n 's/^==[0-9]*== Collected : \([0-9]*\)$/\1/p' "$work/log")
triangles=$(sed -n 's/^ *"output_triangles": \([0-9]*\),*$/\1/p' "$work/stats.json")
[[ -n $instructions && -n $triangles ]] || { echo "$0: could not read the counts" >&2; cat "$work/log" >&2; exit 1; }
echo "$mesh at $eps $*: $instructions instructions, $triangles triangles, $((instructions / triangles)) per triangle"
