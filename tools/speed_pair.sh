#!/usr/bin/env bash
# Wall-time comparison of two conetrack binaries on this shared, noisy machine: `conetrack eval` of each clip with
# both binaries at the same time, one per core, for several rounds, so that the load of other jobs falls on both
# alike; prints each pair's tracker_ms_per_frame and their ratio, and per clip the median ratio and its range.
# Wall times of one binary moved by up to 40 % between rounds here; the -O2 / -O3 ratio measured side by side stayed
# within 0.90-0.94 over six rounds (tracker/BENCHMARKS.md AI1). Both runs share the machine's memory bandwidth
# and caches, so a ratio is not a one-core speed. Instruction counts (tools/callgrind_track.sh) are steadier but
# are not time.
#
#   tools/speed_pair.sh [-s] [-r ROUNDS] [-f FRAMES] [-o OUT_DIR] [-c "CLIP ..."] [-d MOTIONS_DIR] OLD_BIN NEW_BIN
#                       [-- eval options]
#   e.g. tools/speed_pair.sh -r 4 -c "05_04 07_01" old/conetrack build/tools/conetrack
#
# -s: one run at a time instead (even rounds run NEW first): the one-core figure, but noisier. The two can
# disagree: -O3 against -O2 gave x0.90-0.94 side by side and x0.94-0.96 one at a time (AI1); the x86-64-v3 build
# against the portable one x0.91-0.93 side by side and x0.84 one at a time (AI2).
# Defaults: 3 rounds, 300 frames, the five clips of ../shared/data/motions, OUT_DIR /tmp/conetrack-speed-pair.
# Each pair also compares the two runs' per_frame.csv without the timing columns and says whether the results are
# the same: a change meant to be a pure speed-up must say "same".
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
motions=$root/../shared/data/motions
rounds=3
frames=300
clips="07_01 09_01 16_07 05_04 115_06"
out=/tmp/conetrack-speed-pair
usage() { sed -n '2,19p' "$0" | sed 's/^# \{0,1\}//'; exit 2; }
sequential=0
while getopts "sr:f:o:c:d:h" opt; do
  case $opt in
    s) sequential=1 ;;
    r) rounds=$OPTARG ;;
    f) frames=$OPTARG ;;
    o) out=$OPTARG ;;
    c) clips=$OPTARG ;;
    d) motions=$OPTARG ;;
    *) usage ;;
  esac
done
shift $((OPTIND - 1))
[ $# -ge 2 ] || usage
old=$1 new=$2
shift 2
[ $# -gt 0 ] && [ "$1" = "--" ] && shift
for b in "$old" "$new"; do [ -x "$b" ] || { echo "$0: $b: not an executable" >&2; exit 1; }; done
[[ "$rounds" =~ ^[1-9][0-9]*$ ]] || { echo "$0: -r wants a positive number, got '$rounds'" >&2; exit 2; }
for c in $clips; do
  [ -f "$motions/$c.bvh" ] || { echo "$0: $motions/$c.bvh: not found (-d, -c)" >&2; exit 1; }
done
mkdir -p "$out"
n=$(( rounds * $(wc -w <<< "$clips") ))
mode="side by side"
[ $sequential = 1 ] && mode="one at a time"
echo "speed_pair: $rounds round(s) x clips $clips, $frames frames, $mode, results in $out" >&2
echo "  old: $old" >&2
echo "  new: $new" >&2
k=0
for r in $(seq 1 "$rounds"); do
  for c in $clips; do
    k=$((k + 1))
    echo "  [$k/$n] round $r, $c" >&2
    sides="old new"
    [ $sequential = 1 ] && [ $((r % 2)) = 0 ] && sides="new old"
    pids=()
    for side in $sides; do
      bin=$old
      [ $side = new ] && bin=$new
      "$bin" eval --motion "$motions/$c.bvh" --frames "$frames" --quiet --report "$out/$c.r$r.$side" "$@" \
        > "$out/$c.r$r.$side.log" 2>&1 &
      if [ $sequential = 1 ]; then
        wait $! || { echo "$0: $bin failed on $c, see $out/$c.r$r.$side.log" >&2; exit 1; }
      else
        pids+=($!)
      fi
    done
    for pid in "${pids[@]}"; do
      wait "$pid" || { echo "$0: a run of $c failed, see $out/$c.r$r.*.log" >&2; exit 1; }
    done
  done
done
python3 - "$out" "$rounds" $clips <<'PY'
import csv, json, statistics, sys
out, rounds, clips = sys.argv[1], int(sys.argv[2]), sys.argv[3:]

def results(path):  # per_frame.csv without its timing columns
    rows = list(csv.reader(open(path)))
    keep = [i for i, name in enumerate(rows[0]) if not name.startswith("ms_")]
    return [[row[i] for i in keep] for row in rows[1:]]

print("| clip | round | old ms | new ms | new / old | results |")
print("| --- | --- | --- | --- | --- | --- |")
summary = []
for c in clips:
    ratios = []
    for r in range(1, rounds + 1):
        base = f"{out}/{c}.r{r}"
        ms = [json.load(open(f"{base}.{s}/summary.json"))["tracker_ms_per_frame"] for s in ("old", "new")]
        same = results(f"{base}.old/per_frame.csv") == results(f"{base}.new/per_frame.csv")
        ratios.append(ms[1] / ms[0])
        print(f"| {c} | {r} | {ms[0]:.2f} | {ms[1]:.2f} | {ratios[-1]:.3f} | {'same' if same else 'DIFFERENT'} |")
    summary.append((c, statistics.median(ratios), min(ratios), max(ratios)))
print()
for c, med, lo, hi in summary:
    print(f"{c}: new / old median {med:.3f} (range {lo:.3f}-{hi:.3f} over {rounds} round(s))")
PY
