#!/bin/sh
# systemd/conetrackd.service: `systemd-analyze verify` must print nothing on
# the build tree's copy of the unit (it exits 0 on warnings, so the output is
# what is checked), and the unit must keep the options issue 5 asks for.
# Usage: systemd_verify_test.sh UNIT_FILE ; exit 77 (skipped) without systemd-analyze.
unit="$1"
[ -f "$unit" ] || { echo "FAIL: no unit file '$unit' (was conetrackd built?)"; exit 1; }
fail=0
for opt in '^Type=notify$' '^WatchdogSec=' '^Restart=on-failure$' '^StateDirectory=' '^LimitRTPRIO=' \
           '^NoNewPrivileges=yes$' '^ProtectSystem=strict$' '^ExecStart=/'; do
  grep -q "$opt" "$unit" || { echo "FAIL: $unit lacks a line matching $opt"; fail=1; }
done
exec_path=$(sed -n 's/^ExecStart=\([^ ]*\).*/\1/p' "$unit")
[ -x "$exec_path" ] || { echo "FAIL: ExecStart names '$exec_path', which is not an executable"; fail=1; }
if ! command -v systemd-analyze >/dev/null 2>&1; then
  echo "SKIP: systemd-analyze not installed (apt-get install systemd); option checks: $([ $fail = 0 ] && echo passed || echo FAILED)"
  [ $fail = 0 ] && exit 77 || exit 1
fi
out=$(SYSTEMD_LOG_LEVEL=notice systemd-analyze verify "$unit" 2>&1)
if [ -n "$out" ]; then
  echo "FAIL: systemd-analyze verify $unit printed:"
  echo "$out"
  fail=1
else
  echo "systemd-analyze verify $unit: no output (clean)"
fi
exit $fail
