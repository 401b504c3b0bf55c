#!/usr/bin/env bash
# make bench:    benchmarks/run.sh bench     every benchmarks/bench_*.py, each printing its table, and the
#                                            coupled left-heart loop (bench_fsei --coupled)
# make validate: benchmarks/run.sh validate  the slow tests, then every benchmarks/validate_*.py (writes docs/)
set -uo pipefail
cd "$(dirname "$0")/.."
kind=${1:-bench}
status=0
if [ "$kind" = validate ]; then
  .venv/bin/python -m pytest -q -m slow || status=1
fi
for f in benchmarks/"$kind"_*.py; do
  name=$(basename "$f" .py)
  echo "== $name"
  .venv/bin/python -m "benchmarks.$name" || { echo "!! $name failed"; status=1; }
done
if [ "$kind" = bench ]; then
  echo "== bench_fsei --coupled (the coupled left-heart loop at 2.5 mm, by part)"
  .venv/bin/python -m benchmarks.bench_fsei --coupled --coupled-mm 2.5 --coupled-steps 30 \
    || { echo "!! bench_fsei --coupled failed"; status=1; }
fi
exit $status
