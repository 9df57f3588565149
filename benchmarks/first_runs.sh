#!/usr/bin/env bash
# The first and second `softstart run` of problems/paper.yaml and problems/slack_start.yaml on an empty compile
# cache, then `softstart compile` and a third run; whole commands in fresh interpreters (wall seconds, one run
# each: pair with farm-bench for spreads). With OLD_SRC=/path/to/an/older/checkout/src, the same for that
# revision (before 0.5.0 a background builder compiled after the command: the script waits for it instead of
# running `compile`, and counts the builder processes still running after the second run).
# Usage: benchmarks/first_runs.sh   or   OLD_SRC=/tmp/old/src benchmarks/first_runs.sh
set -euo pipefail
cd "$(dirname "$0")/.."
src="${OLD_SRC:-$PWD/src}"
timed() { local t0 t1; t0=$(date +%s.%N); env PYTHONPATH="$src" SOFTSTART_CACHE="$cache" python -m softstart.cli "$@" >/dev/null; t1=$(date +%s.%N); echo "$t1 - $t0" | bc; }
for p in paper slack_start; do
  cache=$(mktemp -d); out=$(mktemp -d)
  first=$(timed run "problems/$p.yaml" --out "$out/1")
  left1=$(pgrep -f "_builder.py $cache" | wc -l || true)
  second=$(timed run "problems/$p.yaml" --out "$out/2")
  left=$(pgrep -f "_builder.py $cache" | wc -l || true)
  if [ -n "${OLD_SRC:-}" ]; then
    t0=$(date +%s.%N); while pgrep -f "_builder.py $cache" >/dev/null; do sleep 0.2; done
    warm="the builder went on $(echo "$(date +%s.%N) - $t0" | bc | xargs printf '%.1f') s after the second run"
  else
    warm="softstart compile $(timed compile | xargs printf '%.1f') s"
  fi
  third=$(timed run "problems/$p.yaml" --out "$out/3")
  printf '%s: first %.2f s, second %.2f s (processes left behind after the first: %s, after the second: %s); %s; third %.2f s (%.2f of the first)\n' \
    "$p" "$first" "$second" "$left1" "$left" "$warm" "$third" "$(echo "$third / $first" | bc -l)"
  rm -rf "$cache" "$out"
done
