#!/bin/bash
# Ghost figures for issue 21: movers sets from the shared equirects, rendered from the true cameras.
# usage (from the repo root): bench/seams_ghosts.sh BIN OUT > table.md   [MODES="multiband:optimal"]
# then FLOOR=1 for the single-photo floor of the same sets.
# W=4096 SIZE="--width 1280 --height 960": the photos and the mosaic at twice the scale (a new OUT:
# the sets are made once per OUT), where the resampled rim of a disc is half the fraction.
set -e
BIN=$1; OUT=$2; mkdir -p $OUT
P=${P:-$(../shared/bench/setup.sh | tail -1)}
B=../shared/bench
D=../shared/data
W=${W:-2048}
echo "| set | seed | blend/seams | ghost % | movers twice | cut into a piece | render s |"
echo "|---|---|---|---|---|---|---|"
for eq in jordan storfors; do
  case $eq in jordan) E=$D/equirect-jordan-pond/jordan-pond-4096x2048.jpg;; storfors) E=$D/equirect-storforsen4/storforsen4-equirect-8192x4096.jpg;; esac
  for layout in row3 row1; do
    case $layout in row1) G="0:12"; FOV=60;; row3) G="-35:8,0:12,35:8"; FOV=60;; esac
    for seed in 3 4 5; do
      S=$OUT/${eq}_${layout}_$seed
      if [ ! -d $S/static ]; then
        $P $B/synth.py $E $S/static --grid=$G --fov $FOV ${SIZE:-} --seed $seed >/dev/null 2>&1
        $P $B/synth.py $E $S/movers --grid=$G --fov $FOV ${SIZE:-} --movers 12 --seed $seed >/dev/null 2>&1
      fi
      for mode in ${MODES:-feather:nearest multiband:nearest multiband:optimal}; do
        bl=${mode%:*}; se=${mode#*:}
        $BIN render $S/static/truth.json $S/static --width $W --blend $bl --seams $se -o $S/st_${bl}_${se}.png >/dev/null 2>&1
        t0=$(date +%s.%N)
        $BIN render $S/movers/truth.json $S/movers --width $W --blend $bl --seams $se -o $S/mv_${bl}_${se}.png >/dev/null 2>&1
        t1=$(date +%s.%N)
        read g c p n <<< "$($P $B/ghosts.py $S/st_${bl}_${se}.png $S/mv_${bl}_${se}.png 12 $(python3 -c "print($W/360)") 2>&1)"
        echo "| $eq $layout | $seed | $bl/$se | $(python3 -c "print(round(100*$g,1))") | $c | $p | $(python3 -c "print(round($t1-$t0,2))") |"
      done
    done
  done
done
# The measure's floor: photo 0 of each set warped alone (no blending), FLOOR=1.
if [ -n "${FLOOR:-}" ]; then
  for S in $OUT/*_*_*; do
    for d in static movers; do
      python3 -c "
import json;t=json.load(open('$S/$d/truth.json'));t['images']=t['images'][:1];t['adjacency']=[]
json.dump(t,open('$S/$d/one.json','w'))"
      $BIN render $S/$d/one.json $S/$d --width $W --blend feather -o $S/one_$d.png >/dev/null 2>&1
    done
    echo "floor $(basename $S): $($P $B/ghosts.py $S/one_static.png $S/one_movers.png 12 $(python3 -c "print($W/360)"))"
  done
fi
