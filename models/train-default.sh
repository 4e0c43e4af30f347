#!/usr/bin/env bash
# Trains the default model from scratch with its one recipe (models/README.md, "The recipe"), in chunks that
# survive a new machine.
#
# The run's schedules (teacher forcing, the ramp, the learning rate's decay from 4e-4) run on the clock of a
# 480-minute plan, so that chunks of any length make the same run. At its end the saves from 445 to 480 minutes
# are averaged (stochastic weight averaging: single saves swing from one to the next) into CKPT/final.pt, and the
# compact state becomes that mean: the model to export (models/README.md, "Rebuilding the model").
#
# Each call continues the run (CKPT/last.pt) or, on a machine without it, rebuilds it from the compact state (the
# decoder as a model file, comet.json, the encoder in float16, the validation log; Adam starts afresh and the
# drift pool from data), trains CHUNK more training minutes, and writes the compact state back. The averaged
# saves must lie on one machine: the last chunk covers the 35 minutes from 445 on.
#
# DATA is a `comet prep --onset-stop` folder: its walks also set off from standing and stop (the data's walks start
# and end in motion).
#
# The networks run under bf16 autocast on CUDA and on a CPU with bf16 matrix hardware (the trainer's
# --precision auto), in float32 elsewhere; both validate alike at equal transitions (models/README.md,
# "Training throughput").
#
# Usage: models/train-default.sh DATA CKPT [CHUNK_MINUTES] [extra train arguments, e.g. --device cuda]
# Environment: COMET_PROCS (default 2: data-parallel processes of one thread each, the faster way on two cores),
# COMET_TRAIN_STATE (default models/train-run: the compact state read where CKPT is new, and written after each
# chunk; it holds the shipped model's finished run, so a new run names a new folder).
set -euo pipefail
if [ $# -lt 2 ]; then
  echo "usage: $0 DATA CKPT [CHUNK_MINUTES] [train arguments...]" >&2
  exit 2
fi
data=$(realpath "$1") out=$(realpath -m "$2")
shift 2
chunk=110
if [ $# -gt 0 ] && [[ "$1" =~ ^[0-9]+([.][0-9]+)?$ ]]; then chunk=$1; shift; fi
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
cd "$here"
py=.venv/bin/python
export PYTHONPATH=.
state=${COMET_TRAIN_STATE:-$here/train-run}
rgf="$here/rgf-walk-gmm.json"
plan=480
procs=${COMET_PROCS:-2}

if ! "$py" -c "import json,sys; sys.exit(json.load(open(sys.argv[1])).get('onset_stop_clips', 0) == 0)" "$data/manifest.json" 2>/dev/null; then
  echo "$0: $data holds no onset-and-stop walks: prepare it with 'comet prep --onset-stop'" >&2
  exit 2
fi
[ -f "$rgf" ] || { echo "$0: $rgf is missing (fit it: python -m comet_train.gmm, models/README.md)" >&2; exit 1; }
minutes_of() { "$py" -c "import torch,sys; print(torch.load(sys.argv[1], map_location='cpu', weights_only=False)['state']['seconds'] / 60)" "$1"; }
before() { "$py" -c "import sys; sys.exit(not float(sys.argv[1]) < float(sys.argv[2]))" "$1" "$2"; }
# Writes the compact state of a checkpoint.
keep_state() {
  mkdir -p "$state"
  "$py" -m comet_train.export --checkpoint "$1" --data "$data" --out "$state/comet.onnx"
  "$py" -m comet_train.encoder_file --checkpoint "$1" --out "$state/encoder.pt"
  cp "$2/log.jsonl" "$state/log.jsonl"
  echo "compact state in $state"
}

recipe=(--data "$data" --resume --threads 1 --log-every 5 --keep-snapshots --epochs 1000
  --batch 512 --steps 30
  # Scheduled sampling: teacher forcing, a ramp, then a fifth of the steps stay teacher-forced. The rollouts grow
  # from 10 steps to 30 over the ramp: teacher-forced steps are one-step samples, and shorter windows make three
  # times the updates for the same work (bench/recipe-to-loss.sh).
  --tf-until 0.01 --ramp-until 0.1 --p-ar-final 0.8 --steps-from 10
  --prior-z-frac 0.75
  # What the data asks of every rollout: planted feet stay put and on the floor, no foot under it, and (here and in
  # the pool) the lowest foot slides no more than 0.3 cm a frame (NOTES.md's foot skate as a loss).
  --w-contact 3000 --w-floor 2000 --w-skate 30000
  # Goals over the data's whole range; no goal means stand.
  --extreme-goal-frac 0.3 --still-frac 0.1 --stand-when-free --rest-start-frac 0.2
  # Walks that set off from standing (the onset-and-stop copies: 18,160 windows), drawn for a fifth of the rows, and
  # hands that rise within a second after the rollout with their highest point a goal (38,267 windows): with goals
  # seconds ahead, the data never shows a hand moving because of one.
  --onset-frac 0.2 --reach-frac 0.15
  # A hand that rises 0.3 m in its window always has its goal, so that no hand rises unasked: the raise-hands clips
  # start from a common standing pose, and after their starts alone the plain step raised both hands whatever the
  # goal, and stood.
  --hands-when-asked
  # The drift pool, from the end of the ramp on: goal-free and goal-carrying runs of about 10 s, a share under RGF
  # (alpha 0.1), kept on the floor (the lowest foot joint within 2 cm of it) and near the data's poses,
  # each step the plain decoder's (with intention guidance the root's step outran the legs and the walk glided).
  # Half the walkers' goals are wrist goals over the single-joint protocol's range. Without a goal, or on it, they
  # stand; otherwise they walk onto it (a wrist goal: to within reach) at a pace, slowing over the last 0.3 m;
  # within 1 m the goal joint reaches for it. A walker still far from its goal pays for the last third of a second
  # of its pelvis, feet and wrists lying far from every walk of the data, and the nearest-frame loss compares
  # joint velocities as well, so that walking there means stepping (models/README.md: a pace alone is met by
  # gliding; a loss on the planted foot's slide, even at 100, held a standing character still). 40 % of the
  # restarts are clip starts, mostly standing. (With lives of 2 minutes from the start, the pool left the floor by
  # 35-50 cm and its losses undid the walk in minutes; with the stand loss alone, walkers stopped walking.)
  --drift-from 0.1 --drift-pool 256 --drift-steps 10 --drift-skip 10 --drift-life-s 10 --drift-perturb-m 0.15 --drift-rest-frac 0.4
  # A quarter of the walkers' goals is a whole pose (a training row's six controllable joints, 0-2 m away); a wrist
  # walker comes within 0.3 m before the posture reaches. A quarter of the pool lives about 2 minutes (with lives of
  # seconds only, the plain step floated off the floor after a minute of the 10-minute run), and a rollout whose
  # feet are 0.3 m off the floor restarts.
  # Half the whole poses are a reach's top or bottom (--reach-frac's goal frames): most training rows hold the hands
  # down, and from the page's start (its clip waves the right hand) a left-hand-up keyframe raised the right hand.
  # A fifth of the restarts are at a reach (a hand about to rise, or at its top), a walker among them with a
  # pelvis goal, so that the walking losses meet the raise-hands starts too.
  --drift-goal-frac 0.5 --drift-wrist-frac 0.5 --drift-pose-frac 0.25 --drift-pose-reach-frac 0.5 --wrist-reach-m 0.3
  --drift-reach-start-frac 0.2
  --drift-long-frac 0.25 --drift-long-life-s 120 --drift-lost-m 0.3
  --drift-rgf "$rgf" --drift-rgf-frac 0.3 --drift-rgf-alpha 0.1
  --w-ground 500 --drift-foot-max-m 0.02 --w-nearest 600 --nearest-velocity-s 0.2 --nearest-quantile 0.9
  --w-stand 1 --w-progress 2 --progress-mps 1.0 --progress-arrive --w-reach 6 --w-walking 300
  # "On a goal" is within 5 cm, half the protocols' success radius: asked for 10 cm, the walkers stopped at its
  # edge, and with 2-6 joints controlled D.2 counted most of them 10-16 cm out.
  --reach-within-m 0.05
  # A walker whose goal lies more than 30 degrees off its heading, and 0.5 m or more beyond where its pace ends,
  # turns toward it at up to 1.5 rad/s: the pace loss gives one facing away no gradient toward turning round, and
  # it stood (pelvis goals behind were not reached).
  --w-turn 1 --turn-rps 1.5 --turn-from-m 0.5
  # A walker far from its goal carries its hands at the data's walking heights (under 1.21 m, their 99th
  # percentile): hands once up stayed up and the walker stood, however far its goal (from raise-hands starts, and
  # in the 10-minute run without RGF after 30-100 s; at weight 4 still there).
  --w-walking-hands 20)

train() {
  if [ "$procs" -gt 1 ]; then
    .venv/bin/torchrun --standalone --nproc-per-node "$procs" -m comet_train.train "${recipe[@]}" "$@"
  else
    "$py" -m comet_train.train "${recipe[@]}" --threads 2 "$@"
  fi
}

mkdir -p "$out"
if [ -f "$out/final.pt" ]; then
  echo "done: CKPT/final.pt is the model (export it: models/README.md)"
  exit 0
fi
if [ ! -f "$out/last.pt" ] && [ -f "$state/comet.onnx" ]; then
  "$py" -m comet_train.from_onnx --onnx "$state/comet.onnx" --encoder "$state/encoder.pt" --out "$out"
  [ -f "$state/log.jsonl" ] && cp "$state/log.jsonl" "$out/log.jsonl"
fi
minutes=0
[ -f "$out/last.pt" ] && minutes=$(minutes_of "$out/last.pt")
if ! before "$minutes" "$plan" && ! ls "$out"/snapshots/*.pt > /dev/null 2>&1; then
  # Rebuilt from a finished run's compact state, which is already the mean.
  cp "$out/last.pt" "$out/final.pt"
  echo "done: CKPT/final.pt is the finished run of $state (export it: models/README.md);"
  echo "to train from scratch, point COMET_TRAIN_STATE at a new folder"
  exit 0
fi
stop=$("$py" -c "import sys; print(min(float(sys.argv[1]) + float(sys.argv[2]), float(sys.argv[3])))" "$minutes" "$chunk" "$plan")
echo "training minutes $minutes -> $stop of $plan"
train --out "$out" --max-minutes "$plan" --stop-minutes "$stop" --lr 4e-4 --decay-from 0.7 "$@"
if before "$(minutes_of "$out/last.pt")" "$plan"; then
  keep_state "$out/last.pt" "$out"
  exit 0
fi
"$py" -m comet_train.average --run "$out" --from-minutes 445 --to-minutes "$plan.5" --out "$out/final.pt" --data "$data"
keep_state "$out/final.pt" "$out"
echo "done: CKPT/final.pt is the model (export it: models/README.md)"
