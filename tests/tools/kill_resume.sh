#!/usr/bin/env bash
# Crash safety of the long jobs (issue: robustness): runs `synth` or `train` once uninterrupted,
# then again in a fresh folder killed with SIGKILL at pseudo-random moments (seeded) until at
# least 5 kills hit a running process, resuming each time, and finally to completion. After every
# kill the visible artifacts must be complete (synth: every shard listed in the folder opens and
# reads; train: `latest` names a complete checkpoint); at the end the artifacts must be
# bit-identical to the uninterrupted run's (shards; model.safetensors).
# Usage: kill_resume.sh BIN WORK synth|train [DATA (train)]
set -euo pipefail
bin=$1 work=$2 mode=$3 data=${4:-}
rm -rf "$work" && mkdir -p "$work"
RANDOM=20261216
if [ "$mode" = synth ]; then
  cmd=(synth --samples 40 --shard-size 4 --crop-size 32 --seed 3 --threads 2)
  done_marker=manifest.json
else
  cat > "$work/cfg.json" <<'JSON'
{"model": {"dim": 32, "backbone": {"image_size": 32, "channels": [8, 16]}, "dit": {"dim": 32, "depth": 1}},
 "batch": 4, "grasps_per_item": 2, "val_every": 10, "ckpt_every": 3, "log_every": 2, "loader_threads": 1}
JSON
  cmd=(train --config "$work/cfg.json" --data "$data" --steps 36)
  done_marker=model/model.safetensors
fi
t0=$(date +%s.%N)
"$bin" "${cmd[@]}" --out "$work/ref" > "$work/ref.log" 2>&1
t1=$(date +%s.%N)
dur=$(awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%d", (b - a) * 1000 }')
echo "uninterrupted run: ${dur} ms"
kills=0
for attempt in $(seq 1 30); do
  [ "$kills" -ge 5 ] && break
  # A moment in the first 90 % of an uninterrupted run's duration.
  delay_ms=$(( (RANDOM % 90 + 5) * dur / 100 ))
  "$bin" "${cmd[@]}" --out "$work/run" >> "$work/run.log" 2>&1 &
  pid=$!
  sleep "$(awk -v m="$delay_ms" 'BEGIN { printf "%.3f", m / 1000 }')"
  kill -9 "$pid" 2> /dev/null || true
  rc=0
  wait "$pid" 2> /dev/null || rc=$?
  if [ "$rc" -eq 137 ]; then
    kills=$((kills + 1))
    echo "kill $kills at ${delay_ms} ms"
  elif [ "$rc" -eq 0 ]; then
    echo "attempt $attempt finished before its kill at ${delay_ms} ms; starting over"
    rm -rf "$work/run"
    continue
  else
    echo "run failed with status $rc"
    tail -5 "$work/run.log"
    exit 1
  fi
  # What a reader sees after the kill must be complete.
  if [ "$mode" = synth ]; then
    for s in "$work"/run/shard-*.h5; do
      [ -e "$s" ] || continue
      /usr/bin/python3 -c "import h5py, sys; f = h5py.File(sys.argv[1], 'r'); assert f.attrs['schema'] == b'hograspflow-shard' or f.attrs['schema'] == 'hograspflow-shard'; f['rgb'][()]" "$s" \
        || { echo "partial shard visible after kill: $s"; exit 1; }
    done
  elif [ -e "$work/run/latest" ]; then
    ck="$work/run/$(cat "$work/run/latest")"
    for f in model.safetensors state.json; do
      [ -s "$ck/$f" ] || { echo "latest names an incomplete checkpoint: $ck lacks $f"; exit 1; }
    done
  fi
done
[ "$kills" -ge 5 ] || { echo "only $kills kills hit a running process"; exit 1; }
"$bin" "${cmd[@]}" --out "$work/run" >> "$work/run.log" 2>&1
[ -e "$work/run/$done_marker" ] || { echo "resumed run did not finish"; exit 1; }
# The kills must have left work to resume from.
if [ "$mode" = synth ]; then
  grep -q "kept shard" "$work/run.log" || { echo "no resumed run kept a shard"; exit 1; }
else
  grep -q "resuming from" "$work/run.log" || { echo "no run resumed from a checkpoint"; exit 1; }
fi
if [ "$mode" = synth ]; then
  n=0
  for s in "$work"/ref/shard-*.h5; do
    cmp "$s" "$work/run/$(basename "$s")" || { echo "shard differs: $(basename "$s")"; exit 1; }
    n=$((n + 1))
  done
  echo "after $kills kills: $n shards bit-identical to the uninterrupted run"
else
  cmp "$work/ref/model/model.safetensors" "$work/run/model/model.safetensors" \
    || { echo "model differs from the uninterrupted run"; exit 1; }
  echo "after $kills kills: model.safetensors bit-identical to the uninterrupted run"
fi
