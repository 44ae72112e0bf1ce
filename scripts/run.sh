#!/usr/bin/env bash
# Run a job inside the built workspace:
# `scripts/run.sh pytest|pytest-unit|pytest-system|pytest-stress|demo|evaluate|bench [ARGS...]`.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
# shellcheck disable=SC1091
source scripts/env.sh
UNIT=(src/pneu_util/test src/pneu_plant_sim/test src/it2flc_controller/test src/ca_tuner/test
      src/pneu_bringup/test)
PYTEST=(python -m pytest --import-mode=importlib -p no:cacheprovider -q -ra --timeout=600)
job="${1:-pytest}"; shift || true
case "$job" in
  pytest) exec "${PYTEST[@]}" "${UNIT[@]}" test "$@" ;;
  pytest-unit) if [ $# -gt 0 ]; then exec "${PYTEST[@]}" "$@"; else exec "${PYTEST[@]}" "${UNIT[@]}"; fi ;;
  pytest-system) if [ $# -gt 0 ]; then exec "${PYTEST[@]}" "$@"; else exec "${PYTEST[@]}" test; fi ;;
  pytest-stress)
    # the `pytest` job 3 times in a row, one busy loop per core beside it
    # (--cpu-load, defined in the root conftest.py); exit 1 if any run failed
    cores="$(nproc 2>/dev/null || getconf _NPROCESSORS_ONLN)"
    runs=3; failed=0; summary=()
    for ((i = 1; i <= runs; i++)); do
      rc=0
      "${PYTEST[@]}" "${UNIT[@]}" test --cpu-load "$cores" "$@" || rc=$?
      summary+=("stress run $i/$runs: exit $rc")
      echo "${summary[-1]}"
      [ "$rc" -eq 0 ] || failed=$((failed + 1))
    done
    printf '%s\n' "${summary[@]}"
    echo "stress: $failed of $runs run(s) failed (--cpu-load $cores)"
    [ "$failed" -eq 0 ] ;;
  demo) exec python scripts/demo.py "$@" ;;
  evaluate) exec python -c 'import sys; from ca_tuner.cli.evaluate import main; sys.exit(main())' \
    --out out/evaluation "$@" ;;
  bench) exec python bench/run_all.py "$@" ;;
  *) echo "scripts/run.sh: unknown job $job" >&2; exit 2 ;;
esac
