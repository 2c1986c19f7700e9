#!/usr/bin/env bash
# Tries the program on bad input, as a hostile but fair user would, and prints a markdown table:
# the input, the command, the exit code and the message (docs/RELIABILITY.md holds its output).
# Usage: tools/scripts/bad_inputs.sh [WORK_DIR]   (default: a fresh temporary folder; about a minute to
# train the tiny models it needs). Needs build/tools/blocks and the corpus where the program finds it.
set -uo pipefail
cd "$(dirname "$0")/../.."
B="$PWD/build/tools/blocks"
W="${1:-$(mktemp -d /tmp/blocks_bad_inputs.XXXXXX)}"
mkdir -p "$W"
D=""
for d in "${BLOCKS_DATA:-}" data ../shared/data/bisk2016; do
  if [ -n "$d" ] && [ -f "$d/trainset_blank.json.gz" ]; then D="$(cd "$d" && pwd)"; break; fi
done
[ -n "$D" ] || { echo "no corpus found" >&2; exit 2; }
# Tiny models: a baseline and an M5 pair with its grounding model.
[ -f "$W/m2/train_log.json" ] || "$B" train baseline --epochs 1 --out "$W/m2" --data "$D" > /dev/null
[ -f "$W/g/restrictive.blkm" ] || "$B" train grounding --kind restrictive --steps 3000 --coordinate-scale 200 --final-lr 0.01 --eval-points 100 --out "$W/g" > /dev/null
[ -f "$W/m5/train_log.json" ] || "$B" train advice --protocol M5 --epochs 1 --grounding "$W/g/restrictive.blkm" --out "$W/m5" --data "$D" > /dev/null

# Outputs of an earlier run of this script would turn its rows into resumes.
rm -rf "$W"/{r1,r2,r3,r4,r5,r6,r7,r8,e1,e2,e3,e4,e5,e6,e7,e8,e9,s0,s1,s3,s4,s5,s7,t2,merged,twice,i1,x,t,m5x,g2,m2t,m2c,foreign,mine,sc1}
mkdir -p "$W/foreign"; echo '{}' > "$W/foreign/episodes.jsonl"
mkdir -p "$W/mine"; echo mine > "$W/mine/notes.txt"
echo "| # | input | command (W = work folder, D = corpus) | exit | message |"
echo "| --- | --- | --- | --- | --- |"
n=0
row() {  # row DESCRIPTION COMMAND...
  local what="$1"; shift
  n=$((n + 1))
  local out code
  out="$(cd "$W" && "$@" 2>&1 < /dev/null)"; code=$?
  local msg
  msg="$(printf '%s\n' "$out" | grep -m1 -iE 'error|warning|not understood|refus|reads like|taken as|in use' || printf '%s\n' "$out" | head -n1)"
  msg="${msg//|/\\|}"
  local cmd="$*"
  cmd="${cmd//$B/blocks}"; cmd="${cmd//$W/W}"; cmd="${cmd//$D/D}"; cmd="${cmd//|/\\|}"
  echo "| $n | $what | \`${cmd:0:160}\` | $code | ${msg:0:300} |"
}
printf '{"format": "blocks-scene-1", "blocks": [{"position": [0, 0.0762, 0], "weight": 2}]}' > "$W/unknown_field.json"
printf '{"format": "blocks-scene-1", "blocks": [{"position": [0, 0.0762, 0]}, {"position": [0.05, 0.0762, 0]}]}' > "$W/overlap.json"
printf '{"format": "blocks-scene-1", "blocks": [{"position": [1.5, 0.0762, 0]}]}' > "$W/off_table.json"
printf '{"format": "blocks-scene-1", "blocks": [{"position": [0, "a", 0]}]}' > "$W/non_numeric.json"
zcat "$D/devset_blank.json.gz" | head -n 2 > "$W/devset_blank.json"; gzip -kf "$W/devset_blank.json"
mkdir -p "$W/cut" "$W/absurd" "$W/bigx"
head -c 3306 "$D/devset_blank.json.gz" > "$W/cut/devset_blank.json.gz"; cp "$D/trainset_blank.json.gz" "$W/cut/"
zcat "$D/devset_blank.json.gz" | head -n 1 | sed 's/\[\[[-0-9.e]*, [-0-9.e]*, [-0-9.e]*\]/[[50, -3, 50]/' | gzip > "$W/absurd/devset_blank.json.gz"; cp "$D/trainset_blank.json.gz" "$W/absurd/"
zcat "$D/devset_blank.json.gz" | head -n 1 | sed 's/\[\[[-0-9.e]*, /[[1e308, /' | gzip > "$W/bigx/devset_blank.json.gz"; cp "$D/trainset_blank.json.gz" "$W/bigx/"
printf 'the target is in the lower left\nflorp\nquit\n' > "$W/script.txt"
row "data directory that does not exist" "$B" data stats --data /nonexistent/blocks-data
row "model directory that does not exist" "$B" eval --models /nonexistent/models --split dev --data "$D"
row "scene file with an unknown field" "$B" render --scene "$W/unknown_field.json" --out "$W/r1"
row "scene coordinate that is not a number" "$B" render --scene "$W/non_numeric.json" --out "$W/r2"
row "scene with overlapping blocks (render)" "$B" render --scene "$W/overlap.json" --out "$W/r3"
row "scene with a block off the table (render)" "$B" render --scene "$W/off_table.json" --out "$W/r4"
row "image width 0" "$B" render --split dev --index 0 --width 0 --out "$W/r5" --data "$D"
row "instruction index outside the split" "$B" render --split dev --index 99999 --out "$W/r6" --data "$D"
row "truncated gzip split (first 3306 bytes)" "$B" data stats --data "$W/cut"
row "block at (50, -3, 50)" "$B" data stats --data "$W/absurd"
row "block at x = 1e308" "$B" eval --models "$W/m2" --split dev --data "$W/bigx"
row "advice with unknown words only" "$B" episode --models "$W/m5" --split test --index 0 --advice "florp wibble" --out "$W/e1" --data "$D"
row "advice that negates" "$B" episode --models "$W/m5" --split test --index 0 --advice "The target is not in the upper left." --out "$W/e2" --data "$D"
row "advice naming two regions" "$B" episode --models "$W/m5" --split test --index 0 --advice "the upper left and the lower right" --out "$W/e3" --data "$D"
row "hyphenated advice (handled: read as two words)" "$B" episode --models "$W/m5" --split test --index 0 --advice "The target is in the lower-left." --out "$W/e4" --data "$D"
row "corrective advice without a corrective model" "$B" episode --models "$W/m5" --split test --index 0 --advice "move it to the left a bit" --out "$W/e5" --data "$D"
row "advice to a model that takes none" "$B" episode --models "$W/m2" --split test --index 0 --advice "In the upper left." --out "$W/e6" --data "$D"
row "ground: advice it does not understand" "$B" ground --models "$W/g" --advice "florp" --point 0,0.0762,0
row "ground: NaN point" "$B" ground --models "$W/g" --advice "in the top left" --point nan,0,0
row "empty --instruction" "$B" episode --models "$W/m2" --split test --index 0 --instruction "" --out "$W/e7" --data "$D"
row "100 kB instruction (the shell caps one argument at 128 kB; interactive and files take longer)" "$B" episode --models "$W/m2" --split test --index 0 --instruction "$(head -c 100000 /dev/zero | tr '\0' a)" --out "$W/e8" --data "$D"
row "episode --out over a folder that is not an episode's" "$B" episode --models "$W/m2" --split test --index 0 --out "$W/mine" --data "$D"
row "unwritable output path" "$B" episode --models "$W/m2" --split test --index 0 --out /proc/blocks_out --data "$D"
row "simulate resuming episodes it did not write" "$B" simulate --models "$W/m2" --split dev --out "$W/foreign" --data "$D"
row "merge of an incomplete shard" bash -c "'$B' simulate --models '$W/m2' --split dev --shard 0/2 --out '$W/s0' --data '$D' >/dev/null && head -n 100 '$W/s0/episodes.jsonl' > '$W/s0/x' && mv '$W/s0/x' '$W/s0/episodes.jsonl' && '$B' simulate --models '$W/m2' --split dev --shard 1/2 --out '$W/s1' --data '$D' >/dev/null && '$B' merge '$W/s0' '$W/s1' --out '$W/merged'"
row "two simulate runs on one folder" bash -c "'$B' simulate --models '$W/m2' --split dev --out '$W/twice' --data '$D' >/dev/null 2>&1 & sleep 2; '$B' simulate --models '$W/m2' --split dev --out '$W/twice' --data '$D'; c=\$?; wait; exit \$c"
row "interactive: advice before any instruction, then garbage" bash -c "'$B' interactive --models '$W/m5' --split dev --index 0 --out '$W/i1' --data '$D' < '$W/script.txt'"
row "unknown protocol on the command line" "$B" simulate --models "$W/m2" --protocol M10 --out "$W/x" --data "$D"
row "grounding model that does not match the M5 pair" bash -c "cp -r '$W/m5' '$W/m5x' && '$B' train grounding --kind restrictive --steps 30 --eval-points 100 --seed 2 --out '$W/g2' >/dev/null && cp '$W/g2/restrictive.blkm' '$W/m5x/' && '$B' eval --models '$W/m5x' --split dev --data '$D'"
row "truncated model file" bash -c "head -c 1000 '$W/m2/source.blkm' > '$W/m2t.blkm' && mkdir -p '$W/m2t' && cp '$W/m2t.blkm' '$W/m2t/source.blkm' && cp '$W/m2/target.blkm' '$W/m2t/' && '$B' eval --models '$W/m2t' --split dev --data '$D'"
zcat "$D/devset_blank.json.gz" | head -n 1 > "$W/line.json"
mkdir -p "$W/badjson" "$W/nanc" "$W/emptyi" "$W/cutline"
cp "$D/trainset_blank.json.gz" "$W/badjson/"; cp "$D/trainset_blank.json.gz" "$W/nanc/"; cp "$D/trainset_blank.json.gz" "$W/emptyi/"; cp "$D/trainset_blank.json.gz" "$W/cutline/"
{ cat "$W/line.json"; printf '{"states": [[[0, 0.0762, 0]]], "notes": [\n'; } | gzip > "$W/badjson/devset_blank.json.gz"
sed 's/\[\[[-0-9.e]*, /[[NaN, /' "$W/line.json" | gzip > "$W/nanc/devset_blank.json.gz"
python3 -c "import json,sys; t=json.loads(open(sys.argv[1]).read()); t['notes'][0]['notes'][0]='   '; print(json.dumps(t))" "$W/line.json" | gzip > "$W/emptyi/devset_blank.json.gz"
zcat "$D/devset_blank.json.gz" | head -n 3 | head -c -200 | gzip > "$W/cutline/devset_blank.json.gz"
{ printf 'XXXX'; head -c 4000 "$W/m2/source.blkm" | tail -c +5; } > "$W/bad_magic.blkm"; mkdir -p "$W/badmagic"; cp "$W/bad_magic.blkm" "$W/badmagic/source.blkm"; cp "$W/m2/target.blkm" "$W/badmagic/"
printf '{"format": "blocks-scene-1", "blocks": [{"position": [0, 0.07' > "$W/cut_scene.json"
row "corpus line that is not JSON (a task cut mid-line, then re-gzipped)" "$B" data stats --data "$W/badjson"
row "corpus coordinate NaN" "$B" data stats --data "$W/nanc"
row "corpus instruction that is only spaces" "$B" data stats --data "$W/emptyi"
row "corpus file cut inside its third line (gzip intact)" "$B" data stats --data "$W/cutline"
row "model file with a wrong magic number" "$B" eval --models "$W/badmagic" --split dev --data "$D"
row "scene file cut mid-number" "$B" render --scene "$W/cut_scene.json" --out "$W/r7"
row "shard outside its count" "$B" simulate --models "$W/m2" --split dev --shard 3/2 --out "$W/s3" --data "$D"
row "zero jobs" "$B" simulate --models "$W/m2" --split dev --jobs 0 --out "$W/s4" --data "$D"
row "episode --advice-about something unknown" "$B" episode --models "$W/m5" --split test --index 0 --advice "in the upper left" --advice-about colour --out "$W/e9" --data "$D"
row "table --seeds 0" "$B" table --out "$W/t" --seeds 0 --data "$D"
row "simulate --animate without --images" "$B" simulate --models "$W/m2" --split dev --animate --out "$W/s5" --data "$D"
row "task --animate with --no-images" "$B" task --split dev --index 0 --gold --animate --no-images --out "$W/t2" --data "$D"
row "train auto, a number for a true-or-false option" "$B" train auto --flip 2 --out "$W/x" --data "$D"
row "train baseline --epochs 0" "$B" train baseline --epochs 0 --out "$W/x" --data "$D"
row "an advisor that takes advice (an M5 pair)" "$B" eval --models "$W/m5" --protocol M7 --advisor "$W/m5" --split dev --data "$D"
row "an advisor folder that does not exist" "$B" simulate --models "$W/m5" --protocol M8 --advisor "$W/nowhere" --split dev --out "$W/s6" --data "$D"
row "train grounding, square sampling without squares" "$B" train grounding --kind restrictive --square-sampling symmetric --steps 10 --out "$W/x"
row "train grounding, square word dropout out of range" "$B" train grounding --kind restrictive --centred-squares --square-sampling symmetric --square-word-dropout 1.5 --steps 10 --out "$W/x"
row "train advice, NaN advice fraction" "$B" train advice --protocol M5 --advice-fraction nan --grounding "$W/g/restrictive.blkm" --out "$W/x" --data "$D"
row "train grounding, absurd coordinate scale" "$B" train grounding --kind restrictive --coordinate-scale 1e308 --steps 10 --out "$W/x"
# The regression gate and the registry's recipes.
[ -f "$W/e_dev.json" ] || "$B" eval --models "$W/m2" --split dev --json "$W/e_dev.json" --data "$D" > /dev/null
[ -f "$W/e_test.json" ] || "$B" eval --models "$W/m2" --split test --json "$W/e_test.json" --data "$D" > /dev/null
row "compare --fail-if-worse, NaN margin" "$B" compare "$W/e_dev.json" "$W/e_dev.json" --fail-if-worse --margin nan
row "compare --fail-if-worse, an unknown figure" "$B" compare "$W/e_dev.json" "$W/e_dev.json" --fail-if-worse --figures colour-mean
row "compare --fail-if-worse, a figure the files lack" "$B" compare "$W/e_dev.json" "$W/e_dev.json" --fail-if-worse --figures placement-mean
row "compare, files of different splits" "$B" compare "$W/e_dev.json" "$W/e_test.json" --fail-if-worse
row "train recipe, an M5 without its grounding model" "$B" train recipe --family m5 --scale smoke --out "$W/x" --data "$D"
row "train grounding --recipe beside one of the recipe's options" "$B" train grounding --recipe squares --embed 32 --out "$W/x"
# Corpus folders with a checksum list naming what is no file of theirs, or a task twice.
mkdir -p "$W/fifo" "$W/dotdot" "$W/twicetask" "$W/crosstask"
for f in fifo dotdot twicetask crosstask; do cp "$D"/{trainset,devset,testset}_blank.json.gz "$W/$f/"; chmod u+w "$W/$f"/*; done
[ -p "$W/fifo/pipe" ] || mkfifo "$W/fifo/pipe"
{ cat "$D/SHA256SUMS"; printf '%064d  pipe\n' 0; } > "$W/fifo/SHA256SUMS"
{ cat "$D/SHA256SUMS"; printf '%064d  ../../../../etc/passwd\n' 0; } > "$W/dotdot/SHA256SUMS"
{ zcat "$D/devset_blank.json.gz"; zcat "$D/devset_blank.json.gz" | sed -n 1p; } | gzip > "$W/twicetask/devset_blank.json.gz"
{ zcat "$D/devset_blank.json.gz"; zcat "$D/testset_blank.json.gz" | sed -n 3p; } | gzip > "$W/crosstask/devset_blank.json.gz"
row "SHA256SUMS naming a FIFO (never read)" timeout 60 "$B" data verify --data "$W/fifo"
row "SHA256SUMS naming ../../../../etc/passwd" "$B" data verify --data "$W/dotdot"
row "a dev task given twice (--no-verify)" "$B" --no-verify data stats --data "$W/twicetask"
row "a test task copied into dev (--no-verify)" "$B" --no-verify data stats --data "$W/crosstask"
rm -rf "$W/m2c"; cp -r "$W/m2" "$W/m2c"
row "eval of one model folder given twice" "$B" eval --models "$W/m2" "$W/m2/" --split dev --data "$D"
row "eval of a model folder and its copy" "$B" eval --models "$W/m2" "$W/m2c" --split dev --data "$D"
python3 -c "import json,sys; j=json.load(open(sys.argv[1])); j['rows'][0]['target']['errors'][7]=1e308; open(sys.argv[2],'w').write(json.dumps(j))" "$W/e_dev.json" "$W/e_absurd.json"
python3 -c "import json,sys; j=json.load(open(sys.argv[1])); j['rows'].append(j['rows'][0]); open(sys.argv[2],'w').write(json.dumps(j))" "$W/e_dev.json" "$W/e_twice.json"
row "compare, a per-instruction error of 1e308" "$B" compare "$W/e_dev.json" "$W/e_absurd.json"
row "compare --model-b, one model's row twice" "$B" compare "$W/e_dev.json" "$W/e_twice.json" --model-b M2
row "render into a folder of other files" "$B" render --split dev --index 0 --out "$W/mine" --data "$D"
printf '{"split": "dev", "index": 18446744073709551615, "source": [0, 0.0762, 0], "target": [0, 0.0762, 0]}\n' > "$W/huge_index.jsonl"
row "predictions index past int64" "$B" score --split dev --predictions "$W/huge_index.jsonl" --out "$W/sc1" --data "$D"
row "shard with a leading zero" "$B" simulate --models "$W/m2" --split dev --shard 01/2 --out "$W/s7" --data "$D"
