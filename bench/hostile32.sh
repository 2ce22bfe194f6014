#!/bin/bash
# Issue 32's native cases against one build: one markdown cell per case (exit, seconds, last line).
# usage: bench/hostile32.sh BIN WORK > cases.tsv   (WORK: a folder made afresh for the inputs;
# EXIFSET=DIR adds case 8, DIR holding JPEGs one of which has an absurd EXIF). docs/limits.md.
B=$1; W=$2; rm -rf $W; mkdir -p $W; cd $W
$B synth good --grid 0:8 --hfov 70 --width 320 --height 240 --seed 1 2>/dev/null
cell() { # name, then the command (via sh -c), with a timeout of 120 s
  local name=$1; shift
  local t0=$(date +%s.%N)
  timeout -k 5 -s INT 120 sh -c "$*" > out.txt 2> err.txt; local rc=$?
  local t=$(echo "$(date +%s.%N) - $t0" | bc)
  local msg=$(grep -v '^\s*$' err.txt | grep -v '^  - ' | tail -1 | cut -c1-140 | sed 's/|/\\|/g')
  [ -n "$EXTRA" ] && msg="$msg [$(eval "$EXTRA")]"
  printf '%s\t%s\n' "$name" "exit $rc, $(printf %.1f $t) s: $msg"
  EXTRA=
}
A="$B align good --init good/init.json -q"
mkdir -p out elsewhere; echo victim > elsewhere/victim.txt
EXTRA='echo victim.txt $(stat -c %s elsewhere/victim.txt) bytes'
cell "1 planted symlink at the .part name" "ln -s $W/elsewhere/victim.txt out/.planted.json.\$\$.part; exec $A -o out/planted.json"
mkfifo fifo.json; mknod dev.json c 1 3; ln -s elsewhere/victim.txt link.json
EXTRA='stat -c %F fifo.json'; cell "2 -o a FIFO" "$A -o fifo.json"
EXTRA='stat -c %F dev.json'; cell "2 -o a device node" "$A -o dev.json"
EXTRA='stat -c %F link.json'; cell "2 -o a symlink" "$A -o link.json"
$B align good --init good/init.json -q -o good/cams.json 2>/dev/null
python3 - <<'PY'
import json
d=json.load(open('good/cams.json')); d['images'][5]['name']='./img_002.png'; json.dump(d,open('dup.json','w'))
d['images'][5]['name']='img_005.png'
for e in d['images']: e['placed']=False
json.dump(d,open('none.json','w'))
d=json.load(open('good/init.json')); d['images'][5]['name']='.//img_002.png'; json.dump(d,open('dupinit.json','w'))
t=open('good/init.json').read(); open('bom.json','w').write('\ufeff'+t)
d=json.load(open('good/init.json')); d['images'][1]['q']=d['images'][1]['q']+[0.5]; json.dump(d,open('long.json','w'),indent=1)
PY
cell "5 render, ./img_002.png beside img_002.png" "$B render dup.json good --width 512 -o r5.png"
cell "5 align --init, .//img_002.png" "$B align good --init dupinit.json -q -o a5.json"
mkdir same; for i in 0 1 2 3 4 5 6 7; do cp good/img_003.png same/c_$i.png; done
EXTRA="grep -o '\"status\": \"[a-z]*\"' same.json | head -1"
cell "6 eight copies of one photo" "$B align same -o same.json"
cell "7 --levels 1" "$A --levels 1 -o l1.json"
if [ -n "$EXIFSET" ]; then
  EXTRA='grep -o "EXIF is ignored" err.txt || echo no note'
  cell "8 one photo with FocalLength 1e9 mm (photos only)" "$B align $EXIFSET -q -o e8.json"
fi
touch afile
cell "9 demo FILE" "$B demo afile"
cell "9 synth FILE" "$B synth afile --grid 0:8 --hfov 70 --width 320 --height 240"
cell "9 -o /proc/nope/c.json" "$A -o /proc/nope/c.json"
EXTRA='ls big.jpg 2>/dev/null || echo no big.jpg'
cell "10 Ctrl-C during stitch's render" "$B stitch good --init good/init.json -q --width 8192 -o big.jpg 2>err10.txt & P=\$!; until grep -q '^aligned' err10.txt; do sleep 0.05; done; sleep 0.3; kill -INT \$P; wait \$P; rc=\$?; cat err10.txt >&2; exit \$rc"
$B pto good/init.json good -o g.pto 2>/dev/null
awk 'NR==7 && /^i /{sub(/v=0/,"vnan")} {print}' g.pto > nan.pto
cell "11 .pto vnan on image 2" "$B align good --init nan.pto -q -o n11.json"
cell "13 q with 5 numbers" "$B align good --init long.json -q -o l13.json"
cell "13 cameras.json with a BOM" "$B align good --init bom.json -q -o b13.json"
cell "13 --levels 8 on 320×240" "$A --levels 8 -o l8.json"
EXTRA='ls r13.png 2>/dev/null || echo no r13.png'
cell "13 render, no photo placed" "$B render none.json good --width 512 -o r13.png"
T=$(sh -c 'echo $$'); touch -d '2 minutes ago' .p.pto.999999.part 2>/dev/null; cp /dev/null .p.pto.999999.part; touch -d '2 minutes ago' .p.pto.999999.part
EXTRA='ls -a | grep -c "^\.p\.pto\..*part$"'
cell "14 a killed run's .p.pto.PID.part, next write" "$B pto good/init.json good -o p.pto"
