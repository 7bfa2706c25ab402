#!/usr/bin/env bash
# Runs every libFuzzer target in BUILD_DIR/fuzz for SECONDS each, starting from its checked-in
# corpus (fuzz/corpus/<name>/); new interesting inputs go to a scratch folder in the build tree,
# crashes to fuzz/artifacts/. Exits non-zero if any target found a crash.
set -euo pipefail
build=${1:-build-fuzz}
seconds=${2:-60}
root=$(cd "$(dirname "$0")/.." && pwd)
status=0
mkdir -p "$root/fuzz/artifacts"
for bin in "$build"/fuzz/kt_fuzz_*; do
  [[ -x "$bin" ]] || continue
  name=${bin##*/kt_fuzz_}
  scratch="$build/fuzz/corpus-$name"
  mkdir -p "$scratch"
  echo "== fuzzing $name for ${seconds}s"
  if ! "$bin" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 \
      -artifact_prefix="$root/fuzz/artifacts/$name-" "$scratch" "$root/fuzz/corpus/$name" \
      2>"$build/fuzz/$name.log"; then
    echo "!! $name: crash found, see $build/fuzz/$name.log and fuzz/artifacts/"
    tail -30 "$build/fuzz/$name.log"
    status=1
  else
    tail -1 "$build/fuzz/$name.log"
  fi
done
exit $status
