#!/bin/bash
# Every table of BENCHMARKS.md in one sitting, one command after another (issue 25, item 5).
# Usage: tools/bench/sitting.sh OUTDIR [OLDTREE]
#   OUTDIR: where each command's output goes (OUTDIR/log: start, end and load of each step);
#   OLDTREE: a worktree of drive_ros for the sweep rows' "old" column (default: none).
set -u
out=$(realpath -m "$1"); old=${2:-}
here=$(cd "$(dirname "$0")/../.." && pwd); py=$here/.venv/bin/python
mkdir -p "$out"; cd "$here" || exit 2
step() { local name=$1; shift
         echo "=== $(date -u +%H:%M:%S) load $(cut -d' ' -f1-3 /proc/loadavg) $name: $*" >> "$out/log"
         "$@" > "$out/$name.out" 2>&1
         echo "=== $(date -u +%H:%M:%S) $name done, exit $?" >> "$out/log"; }
step bench "$py" -m drive_ros.benchmark --controllers --plants --sweeps --repeat 7 \
     --bag-duration 1 --out "$out/bench"
step profile "$py" -m drive_ros.benchmark --profile --bag-duration 1 --out "$out/profile"
step gprofile "$py" -m drive_ros.benchmark --graph-profile --out "$out/gprofile"
step mechanisms "$py" -m drive_ros.benchmark --mechanisms --skip-modes --skip-bag --out "$out/mech"
step realtime "$py" -m drive_ros.benchmark --real-time --skip-modes --skip-bag --repeat 3 \
     --out "$out/rt"
for i in 1 2 3 4 5; do step "point$i" tools/bench/sweep_wall.sh point "$out/sw" "$here" $old; done
for i in 1 2 3; do step "study$i" tools/bench/sweep_wall.sh study "$out/sw" "$here" $old; done
step playbag "$py" -m drive_ros.cli run demo --in-process --set duration=1.0 --out "$out/playbag" \
     --force
bag=$(ls -d "$out"/playbag/bag* | head -1)
for i in 1 2; do
  step "play3_$i" "$py" tools/bench/play_rate_alone.py "$bag" 1.0 --topics /i_s_abc /i_s_dq \
       /rotor_state
  step "play_all_$i" "$py" tools/bench/play_rate_alone.py "$bag" 1.0
done
step soak "$py" -m drive_ros.soak --minutes 10 --out "$out/soak"
step bag4 "$py" -m drive_ros.benchmark --skip-modes --bag-duration 4 --repeat 5 --out "$out/bag4"
