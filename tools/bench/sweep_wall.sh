#!/bin/bash
# Wall of a one-point sweep against the point alone (point), of the one-point sweep alone
# (sweep), and of a 64 x 0.2 s study with --jobs 1 and 2 (study), for the trees given
# (BENCHMARKS.md, Sweeps). Usage:
#   tools/bench/sweep_wall.sh point|sweep|study OUTDIR TREE...   (TREE: a worktree of drive_ros)
# Each tree runs with this checkout's venv; the study's sweep.csv of every run are compared.
set -u
what=$1; out=$2; shift 2
py=$(cd "$(dirname "$0")/../.." && pwd)/.venv/bin/python
wall() { local s e; s=$(date +%s.%N); "$@" >/dev/null 2>&1; e=$(date +%s.%N)
         echo "$e - $s" | bc; }
for tree in "$@"; do
  cd "$tree" || exit 2
  name=$(basename "$tree"); export PYTHONPATH=$tree
  if [ "$what" = point ] || [ "$what" = sweep ]; then
    a=
    [ "$what" = point ] && a="point-alone $(wall "$py" -m drive_ros.cli run demo --in-process \
        --set duration=0.05 --out "$out/pt-$name" --force) "
    b=$(wall "$py" -m drive_ros.cli sweep demo --set duration=0.05 \
        --grid controller.scale.L_q=1.0 --jobs 1 --format csv --out "$out/sw-$name" --force)
    echo "$name load $(cut -d' ' -f1 /proc/loadavg) ${a}one-point-sweep $b"
  else
    for j in 1 2; do
      w=$(wall "$py" -m drive_ros.cli sweep demo --set duration=0.2 \
          --sample 'controller.scale.L_q=uniform(0.8,1.2)' --samples 64 --seed 1 --jobs $j \
          --format csv --out "$out/st-$name-$j" --force)
      echo "$name --jobs $j load $(cut -d' ' -f1 /proc/loadavg) wall $w"
    done
  fi
done
if [ "$what" = study ]; then
  first=$(ls -d "$out"/st-*-1 | head -1)
  for d in "$out"/st-*; do cmp "$first/sweep.csv" "$d/sweep.csv" || exit 1; done
  echo "sweep.csv identical in every run"
fi
