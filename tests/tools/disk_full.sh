#!/usr/bin/env bash
# Full disk / unwritable output (issue: robustness). A complete synthetic dataset and training run
# exist; the same jobs are run again with more work under a file-size limit (RLIMIT_FSIZE, the
# error a full disk gives: writes fail with EFBIG/ENOSPC) and into a read-only folder. Each must
# exit non-zero with a message naming the file, leave the earlier artifacts byte-identical and
# leave no partial or temporary file behind.
# Usage: disk_full.sh BIN WORK
set -euo pipefail
bin=$1 work=$2
rm -rf "$work" && mkdir -p "$work"
synth=(synth --shard-size 4 --crop-size 32 --seed 3 --threads 2 --out "$work/data")
"$bin" "${synth[@]}" --samples 8 > "$work/synth.log" 2>&1
cat > "$work/cfg.json" <<'JSON'
{"model": {"dim": 32, "backbone": {"image_size": 32, "channels": [8, 16]}, "dit": {"dim": 32, "depth": 1}},
 "batch": 4, "grasps_per_item": 2, "val_every": 100, "ckpt_every": 4, "loader_threads": 1}
JSON
"$bin" train --config "$work/cfg.json" --data "$work/data" --steps 4 --out "$work/run" > "$work/train.log" 2>&1
# The artifacts a later job must not damage (logs and the run's config legitimately change).
snapshot() {
  (cd "$work" && find data run -type f \( -name '*.h5' -o -name manifest.json -o -name latest \
    -o -path 'run/ckpt-*' -o -path 'run/model/*' \) | sort | xargs sha1sum)
}
snapshot > "$work/before.sha1"
limited() {  # runs the command with files limited to 16 KiB; SIGXFSZ ignored, so writes fail
  (trap '' XFSZ; ulimit -f 16; exec "$@")
}
expect_failure() {  # name, regex, command...
  local name=$1 regex=$2
  shift 2
  local rc=0
  "$@" > "$work/$name.out" 2> "$work/$name.err" || rc=$?
  [ "$rc" -ne 0 ] || { echo "$name: exited 0"; exit 1; }
  [ "$rc" -lt 128 ] || { echo "$name: killed by signal $((rc - 128))"; cat "$work/$name.err"; exit 1; }
  grep -Eq "$regex" "$work/$name.err" || { echo "$name: stderr does not match '$regex':"; cat "$work/$name.err"; exit 1; }
  echo "$name: exit $rc: $(tail -1 "$work/$name.err")"
}
expect_failure synth_full "shard-[0-9]+.h5: write failed \\(File too large; disk full\\?\\)" \
  limited "$bin" "${synth[@]}" --samples 12
expect_failure train_full "(ckpt|model|latest|safetensors|log).*(write failed|cannot|File too large|disk full)" \
  limited "$bin" train --config "$work/cfg.json" --data "$work/data" --steps 8 --out "$work/run"
chmod a-w "$work/data" "$work/run"
if [ "$(id -u)" = 0 ] && touch "$work/data/.probe" 2> /dev/null; then
  rm -f "$work/data/.probe"  # root ignores permissions: use a path under /proc instead
  expect_failure synth_readonly "cannot create the output folder" "$bin" synth --samples 4 --out /proc/hgf-no/data
else
  expect_failure synth_readonly "(cannot|Permission denied)" "$bin" "${synth[@]}" --samples 12
fi
chmod u+w "$work/data" "$work/run"
snapshot > "$work/after.sha1"
diff "$work/before.sha1" "$work/after.sha1" || { echo "earlier artifacts changed"; exit 1; }
left=$(cd "$work" && find data run -name '*.tmp*' | wc -l)
[ "$left" -eq 0 ] || { echo "temporary files left: $(cd "$work" && find data run -name '*.tmp*')"; exit 1; }
echo "earlier artifacts intact ($(wc -l < "$work/before.sha1") files), no temporary files left"
