#!/usr/bin/env bash
# Run a job inside the built workspace: `scripts/run.sh pytest|pytest-unit|pytest-system|demo|bench`.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
# shellcheck disable=SC1091
source scripts/env.sh
UNIT=(src/pneu_plant_sim/test src/it2flc_controller/test src/ca_tuner/test)
PYTEST=(python -m pytest --import-mode=importlib -p no:cacheprovider -q -ra --timeout=600)
job="${1:-pytest}"; shift || true
case "$job" in
  pytest) exec "${PYTEST[@]}" "${UNIT[@]}" test "$@" ;;
  pytest-unit) if [ $# -gt 0 ]; then exec "${PYTEST[@]}" "$@"; else exec "${PYTEST[@]}" "${UNIT[@]}"; fi ;;
  pytest-system) if [ $# -gt 0 ]; then exec "${PYTEST[@]}" "$@"; else exec "${PYTEST[@]}" test; fi ;;
  demo) exec python scripts/demo.py "$@" ;;
  bench) exec python bench/run_all.py "$@" ;;
  *) echo "scripts/run.sh: unknown job $job" >&2; exit 2 ;;
esac
