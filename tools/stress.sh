#!/usr/bin/env bash
# Stress the suite: N fresh clones, `make test` in each, with two busy background cores.
#
# Usage: tools/stress.sh [N] [REPO]    (defaults: 5, the repository this script is in)
#
# Each run clones REPO (its checked-out commit) into a new directory and runs
# `make test` there while two busy loops keep both cores loaded. The first clone
# builds its venv from PyPI (timed apart); later clones reuse that venv
# (VENV=<first clone>/.venv: `make` reinstalls the package from each clone), unless
# FRESH_VENV=1 makes each clone build its own. Prints one line per run and a summary;
# exits 1 if any run failed. Everything it starts is stopped at the end, by PID.
set -uo pipefail
N=${1:-5}
REPO=${2:-$(git -C "$(dirname "$0")" rev-parse --show-toplevel)}
COMMIT=$(git -C "$REPO" rev-parse HEAD)
WORK=$(mktemp -d /tmp/pc_robust_stress.XXXXXX)
BUSY=()
cleanup() {
    for pid in "${BUSY[@]}"; do kill "$pid" 2>/dev/null; done
    wait 2>/dev/null
}
trap cleanup EXIT
trap 'exit 130' INT TERM

for _ in 1 2; do
    ( while :; do :; done ) &
    BUSY+=($!)
done
echo "stress: $N runs of make test at ${COMMIT:0:12}, 2 busy background loops (PIDs ${BUSY[*]}), in $WORK"

failed=0
times=()
venv=""
for i in $(seq 1 "$N"); do
    dir="$WORK/run$i"
    git clone -q "$REPO" "$dir" && git -C "$dir" checkout -q "$COMMIT"
    args=()
    if [ -n "$venv" ]; then args=(VENV="$venv"); fi
    t0=$(date +%s.%N)
    make -C "$dir" install "${args[@]}" > "$dir/install.log" 2>&1
    t1=$(date +%s.%N)
    make -C "$dir" test "${args[@]}" > "$dir/test.log" 2>&1
    rc=$?
    t2=$(date +%s.%N)
    if [ -z "$venv" ] && [ "${FRESH_VENV:-0}" != 1 ]; then venv="$dir/.venv"; fi
    summary=$(grep -E '^[0-9]+ (passed|failed)|^=+ .*(passed|failed).* =+$' "$dir/test.log" \
              | tail -1 | sed 's/=//g; s/^ *//; s/ *$//')
    load=$(cut -d' ' -f1-3 /proc/loadavg)
    secs=$(awk "BEGIN {print $t2 - $t1}")
    times+=("$secs")
    [ "$rc" -eq 0 ] || failed=$((failed + 1))
    printf 'run %d: exit %d, %s, make test %.0f s (install %.0f s), load %s\n' \
        "$i" "$rc" "${summary:-no summary}" "$secs" "$(awk "BEGIN {print $t1 - $t0}")" "$load"
done
sorted=$(printf '%s\n' "${times[@]}" | sort -n)
median=$(echo "$sorted" | awk '{a[NR]=$1} END {print (NR % 2) ? a[(NR+1)/2] : (a[NR/2] + a[NR/2+1]) / 2}')
printf 'stress: %d of %d runs green; make test min %.0f s, median %.0f s, max %.0f s; logs in %s\n' \
    "$((N - failed))" "$N" "$(echo "$sorted" | head -1)" "$median" "$(echo "$sorted" | tail -1)" "$WORK"
[ "$failed" -eq 0 ]
