#!/bin/sh
# Copy the completed runs of a running sweep (and its manifest) into a folder of our own, so that
# angio-sweep ensemble's metrics cache (analysis/metrics.nc) is written there, not beside the runs.
#   sh scripts/ode-sensitivity/copy_completed.sh /work/main/results/ensemble-tumour-ode results/ensemble-copy
src=$1; dst=$2
mkdir -p "$dst"
cp -p "$src/sweep.json" "$dst/"
grep '"event": "finish"' "$src/runlog.jsonl" | grep '"status": "completed"' \
  | sed 's/.*"run_id": "\([0-9a-f]*\)".*/\1/' | sort -u | while read -r rid; do
    [ -f "$src/$rid.nc" ] && [ ! -f "$dst/$rid.nc" ] && cp -p "$src/$rid.nc" "$dst/"
done
ls "$dst"/*.nc | wc -l
