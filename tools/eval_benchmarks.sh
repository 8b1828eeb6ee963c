#!/usr/bin/env bash
# Runs the evaluation benchmarks of tracker/BENCHMARKS.md and prints a
# Markdown table of their summaries.
#
#   tools/eval_benchmarks.sh [-b BUILD_DIR] [-d MOTIONS_DIR] [-o OUT_DIR] [-f FRAMES] [-a "CLIP CLIP"] [-t]
#
# For every motions/*.bvh clip (6 cameras, 800x600, 30 fps, the first FRAMES
# frames or the whole clip, automatic initialisation):
#   clean    tracking model = rendering model, no noise
#   noisy    --shape-mismatch 0.1 --noise default (jitter 1 px, 3 holes, 2 blobs per view)
# and the sliding ablation (--compare-sliding, clean) on the clips given by -a.
# -t only prints the table of an existing OUT_DIR. Needs jq for the table.
set -euo pipefail

build=$(cd "$(dirname "$0")/.." && pwd)/build
motions=$(cd "$(dirname "$0")/.." && pwd)/../shared/data/motions
out=eval_benchmarks
frames=300
ablation="07_01 05_04"
table_only=0
while getopts "b:d:o:f:a:t" opt; do
  case $opt in
    b) build=$OPTARG ;;
    d) motions=$OPTARG ;;
    o) out=$OPTARG ;;
    f) frames=$OPTARG ;;
    a) ablation=$OPTARG ;;
    t) table_only=1 ;;
    *) echo "usage: $0 [-b BUILD_DIR] [-d MOTIONS_DIR] [-o OUT_DIR] [-f FRAMES] [-a \"CLIPS\"] [-t]" >&2; exit 2 ;;
  esac
done
conetrack=$build/tools/conetrack
[ -x "$conetrack" ] || { echo "$0: no $conetrack (build the conetrack target, or give -b BUILD_DIR)" >&2; exit 2; }
[ -d "$motions" ] || { echo "$0: no motions folder $motions (give -d MOTIONS_DIR)" >&2; exit 2; }
mkdir -p "$out"

run() {  # name clip args...
  local name=$1 clip=$2; shift 2
  echo "== $name: conetrack eval --motion $motions/$clip.bvh --frames $frames $* --report $out/$name" >&2
  "$conetrack" eval --motion "$motions/$clip.bvh" --frames "$frames" "$@" --report "$out/$name" \
    > "$out/$name.log" 2> "$out/$name.err" || echo "$name FAILED (see $out/$name.err)" >&2
  tail -n 3 "$out/$name.log" >&2 || true
}

if [ $table_only = 0 ]; then
  for f in "$motions"/*.bvh; do
    clip=$(basename "$f" .bvh)
    run "clean_$clip" "$clip"
    run "noisy_$clip" "$clip" --shape-mismatch 0.1 --noise default
  done
  for clip in $ablation; do
    run "ablation_$clip" "$clip" --compare-sliding
  done
fi

echo "| run | frames | angle err (deg) | MPJPE (mm) | RMS (px) | median it | mean it | lost | tracker lost | init | ms/frame | init ms |"
echo "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
for s in "$out"/*/summary.json; do
  name=$(basename "$(dirname "$s")")
  jq -r --arg n "$name" '
    def row($nm; $x): "| \($nm) | \($x.frames) | \($x.mean_angle_error_deg*100|round/100) | \($x.mpjpe_mm*10|round/10) | \($x.rms_px*100|round/100) | \($x.median_iterations) | \($x.mean_iterations*100|round/100) | \($x.lost_frames) | \($x.tracker_lost_frames) | \($x.initialisations) | \($x.tracker_ms_per_frame*10|round/10) | \($x.init_ms|round) |";
    row($n + (if .use_sliding then "" else " (no sliding)" end); .),
    (if .ablation then row($n + (if .ablation.use_sliding then " (sliding)" else " (no sliding)" end); .ablation) else empty end)
  ' "$s"
done
