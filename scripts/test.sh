#!/usr/bin/env bash
# The test command (README, .ci/run): lint, the default suite, then the fault-injection soak (slow, run deliberately).
set -uo pipefail
cd "$(dirname "$0")/.."
D="padhoi storage flows tests benchmarks scripts"
.venv/bin/ruff check $D || exit 1
.venv/bin/ruff format --check $D || exit 1

run_pytest() {  # pytest "$@"; exit 5 (nothing collected) is a failure: a suite that tests nothing must not pass
    .venv/bin/python -m pytest "$@"
    local rc=$?
    if [ $rc -eq 5 ]; then echo "pytest $*: collected no tests"; return 1; fi
    return $rc
}

run_pytest || exit $?
# 20 interrupted smoke-size flows ending clean and identical (issue 17's soak, ~5 min on 2 cores)
run_pytest -m slow tests/faults/test_faults_soak.py || exit $?
