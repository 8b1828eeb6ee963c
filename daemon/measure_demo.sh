#!/bin/sh
# Runs the quick-start demo (conetrackd --frames N) alternately with two
# binaries and prints one table row per run from each run's summary: sets
# tracked / dropped, tracker p99, latency median / p99, error vs truth.
# Usage: daemon/measure_demo.sh BASELINE_BIN NEW_BIN [RUNS=3] [FRAMES=300] [OUTDIR=/tmp/conetrackd-measure]
# Each run writes a poses-only session in OUTDIR (its working directory).
set -eu
[ $# -ge 2 ] && [ -x "$1" ] && [ -x "$2" ] || { echo "usage: $0 BASELINE_BIN NEW_BIN [RUNS] [FRAMES] [OUTDIR] (both executables)" >&2; exit 2; }
base=$(readlink -f "$1"); new=$(readlink -f "$2"); runs=${3:-3}; frames=${4:-300}; out=${5:-/tmp/conetrackd-measure}
mkdir -p "$out"; cd "$out"
printf '| run | build | load avg (1 min) at start | acquired | tracked | of which status tracking | dropped | tracker ms median / p99 | latency ms median / p99 | error vs truth mean / median mm |\n|---|---|---|---|---|---|---|---|---|---|\n'
i=1
while [ "$i" -le "$runs" ]; do
  for which in base new; do
    if [ "$which" = base ]; then bin=$base; else bin=$new; fi
    load=$(cut -d' ' -f1 /proc/loadavg)
    log="$out/$which-$i.txt"
    "$bin" --frames "$frames" --quiet > "$log" 2>&1 || true
    awk -v run="$i" -v which="$which" -v load="$load" '
      /^frame sets:/ { acq=$3; for (k=1;k<=NF;k++) { if ($k=="tracked,") tr=$(k-1); if ($k=="dropped") dr=$(k-1) } }
      /^latency:/ { for (k=1;k<=NF;k++) { if ($k=="median") lm=$(k+1); if ($k=="p99") lp=$(k+1) } }
      /^stage cost:/ { for (k=1;k<=NF;k++) if ($k=="tracker") { split($(k+1), a, "/"); tm=a[1]; tp=a[2] } }
      /^accuracy:/ { for (k=1;k<=NF;k++) { if ($k=="mean") em=$(k+1); if ($k=="median") ed=$(k+1); if ($k=="over") ok=$(k+1) } }
      END { printf "| %s | %s | %s | %s | %s | %s | %s | %s / %s | %s / %s | %s / %s |\n", run, which, load, acq, tr, ok, dr, tm, tp, lm, lp, em, ed }' "$log"
  done
  i=$((i + 1))
done
