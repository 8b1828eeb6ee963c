#!/usr/bin/env bash
# The 15 automatic-initialisation runs of tracker/BENCHMARKS.md, Session 4 (E3, E5): 5 clean CMU clips x start
# frames 0 / 15 / 30, 300 frames each, 2 evaluations at a time; prints per run the mean angle error, MPJPE, median
# LM iterations, lost frames, the DOF with the largest mean error (a "flip" when > 25 deg) and the frame-0 error
# of the left / right forearm twist.
#
#   tools/eval_init_runs.sh OUT_DIR [conetrack eval options ...]     e.g. ... /tmp/g --init-twist-alternatives
#   CONETRACK=path/to/conetrack MOTIONS=dir tools/eval_init_runs.sh ...   (defaults: build/tools/conetrack, ../shared/data/motions)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
bin=${CONETRACK:-$root/build/tools/conetrack}
motions=${MOTIONS:-$root/../shared/data/motions}
[ $# -ge 1 ] || { echo "usage: $0 OUT_DIR [eval options ...]" >&2; exit 2; }
out=$1; shift
mkdir -p "$out"
clips="07_01 09_01 16_07 05_04 115_06"
for s in 0 15 30; do for c in $clips; do
  [ -f "$motions/$c.bvh" ] || { echo "$motions/$c.bvh: not found (set MOTIONS)" >&2; exit 1; }
  d=$out/${c}_s$s
  ( "$bin" eval --motion "$motions/$c.bvh" --frames 300 --start $s --quiet --report "$d" "$@" > "$d.log" 2>&1 \
    || echo "$d: eval failed, see $d.log" >&2 ) &
  while [ "$(jobs -r | wc -l)" -ge 2 ]; do sleep 0.5; done
done; done
wait
python3 - "$out" $clips <<'PY'
import csv, json, sys
out, clips = sys.argv[1], sys.argv[2:]
flips, angle, mpjpe = 0, 0.0, 0.0
print(f"{'run':12s} {'angle':>6s} {'MPJPE':>6s} {'med_it':>6s} {'lost':>4s}  {'worst DOF (mean deg)':26s} frame-0 l/r forearm.twist err")
for s in (0, 15, 30):
    for c in clips:
        d = f"{out}/{c}_s{s}"
        try:
            summ = json.load(open(d + "/summary.json"))
        except OSError as e:
            print(f"{c} s{s}: no summary ({e})"); continue
        per = summ["angle_error_deg_per_dof"]; k = max(per, key=per.get)
        r = next(csv.DictReader(open(d + "/per_frame.csv")))
        tw = [abs(float(r[f"{x}_forearm.twist_est_deg"]) - float(r[f"{x}_forearm.twist_true_deg"])) for x in "lr"]
        flip = per[k] > 25; flips += flip; angle += summ["mean_angle_error_deg"]; mpjpe += summ["mpjpe_mm"]
        print(f"{c + ' s' + str(s):12s} {summ['mean_angle_error_deg']:6.2f} {summ['mpjpe_mm']:6.1f} "
              f"{summ['median_iterations']:6g} {summ['lost_frames']:4d}  {k:18s} {per[k]:5.1f}{' FLIP' if flip else '     '}"
              f"  {tw[0]:5.1f} {tw[1]:5.1f}")
print(f"sum angle {angle:.2f}  sum MPJPE {mpjpe:.1f}  flips {flips} of 15")
PY
