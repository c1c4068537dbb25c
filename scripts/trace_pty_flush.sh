#!/usr/bin/env bash
# Which kernel threads run a pty's flush_to_ldisc work, and how long it waits from being
# queued to running (docs/link.md, "Pseudo-terminal latency"): the workqueue trace events
# (workqueue_queue_work, workqueue_execute_start) in a tracefs instance of their own, around
# COMMAND. Needs root (tracefs; mounted at /sys/kernel/tracing if it is not).
#
#   sudo scripts/trace_pty_flush.sh COMMAND [ARGS...]
#   e.g. scripts/trace_pty_flush.sh build/bin/nmpcm-rig run --scenario hover \
#          --controller nmpc-pid --mcu pty --mode realtime --control-rate 1000 --duration 3 -q
#
# Prints the number of flushes, the queue -> execute wait p50/p90/p99/p99.9/max, the
# threads that ran them and the processes and workqueues that queued them.
set -euo pipefail
[ $# -ge 1 ] || { sed -n '2,12p' "$0"; exit 2; }
tr=/sys/kernel/tracing
if [ ! -e "$tr/instances" ]; then
  mount -t tracefs nodev "$tr" || { echo "trace_pty_flush.sh: cannot mount tracefs at $tr" >&2; exit 2; }
fi
inst="$tr/instances/nmpcm-pty-flush-$$"
mkdir "$inst"
out=$(mktemp)
cleanup() {
  echo 0 > "$inst/events/workqueue/workqueue_queue_work/enable" 2>/dev/null || true
  echo 0 > "$inst/events/workqueue/workqueue_execute_start/enable" 2>/dev/null || true
  rmdir "$inst" 2>/dev/null || true
  rm -f "$out"
}
trap cleanup EXIT
echo 8192 > "$inst/buffer_size_kb"
echo 1 > "$inst/events/workqueue/workqueue_queue_work/enable"
echo 1 > "$inst/events/workqueue/workqueue_execute_start/enable"
rc=0
"$@" || rc=$?
echo 0 > "$inst/events/workqueue/workqueue_queue_work/enable"
echo 0 > "$inst/events/workqueue/workqueue_execute_start/enable"
cp "$inst/trace" "$out"
python3 - "$out" <<'EOF'
import re, sys
queued, waits, ran, by = {}, [], {}, {}
pat = re.compile(r'^\s*(\S+)-\d+\s.*?\s(\d+\.\d+): workqueue_(queue_work|execute_start): '
                 r'work struct[= ](\w+)')
for line in open(sys.argv[1]):
    if 'flush_to_ldisc' not in line:
        continue
    m = pat.search(line)
    if not m:
        continue
    comm, t, kind, work = m.group(1), float(m.group(2)), m.group(3), m.group(4)
    if kind == 'queue_work':
        queued[work] = t
        wq = re.search(r'workqueue=(\S+)', line)
        key = comm + ' ' + (wq.group(1) if wq else '?')
        by[key] = by.get(key, 0) + 1
    elif work in queued:
        waits.append((t - queued.pop(work)) * 1e6)
        name = re.sub(r'-[A-Za-z_][\w:.-]*$', '', comm) if comm.startswith('kworker') else comm
        ran[name] = ran.get(name, 0) + 1
if not waits:
    print("no flush_to_ldisc work traced")
    sys.exit(0)
waits.sort()
p = lambda q: waits[min(len(waits) - 1, int(q * len(waits)))]
print("flush_to_ldisc: %d, queue -> execute p50 %.0f us, p90 %.0f, p99 %.0f, p99.9 %.0f, max %.0f"
      % (len(waits), p(.5), p(.9), p(.99), p(.999), waits[-1]))
print("run by:", ", ".join("%s %d" % kv for kv in sorted(ran.items(), key=lambda kv: -kv[1])))
print("queued by:", ", ".join("%s %d" % kv for kv in sorted(by.items(), key=lambda kv: -kv[1])))
EOF
exit $rc
