#!/usr/bin/env bash
# Runs fuzz targets one at a time for SECONDS each (default 600), at the lowest CPU priority,
# and prints one summary line per target: seconds, executions, crashes (artifacts written).
#   fuzz/run.sh                 # every target
#   fuzz/run.sh rules urdf      # some
#   SECONDS_PER_TARGET=60 fuzz/run.sh cdr
set -u
cd "$(dirname "$0")"
secs=${SECONDS_PER_TARGET:-600}
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=(reader cdr vlm_reply rules urdf skill image)
mkdir -p logs
for t in "${targets[@]}"; do
    before=$(ls artifacts/"$t" 2>/dev/null | wc -l)
    start=$(date +%s)
    # -jobs=1: libFuzzer runs the target in a child and writes its log to fuzz-0.log.
    nice -n 19 cargo +nightly fuzz run "$t" -- -max_total_time="$secs" -jobs=1 \
        -print_final_stats=1 > logs/"$t".driver.log 2>&1
    rc=$?
    end=$(date +%s)
    mv -f fuzz-0.log logs/"$t".log 2>/dev/null
    after=$(ls artifacts/"$t" 2>/dev/null | wc -l)
    runs=$(grep -o 'stat::number_of_executed_units: [0-9]*' logs/"$t".log | tail -1 | grep -o '[0-9]*$')
    cov=$(grep -o 'cov: [0-9]*' logs/"$t".log | tail -1 | grep -o '[0-9]*$')
    echo "$t: $((end - start)) s, ${runs:-?} executions, coverage ${cov:-?} edges, $((after - before)) new crash artifacts, exit $rc"
done
