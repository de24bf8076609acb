# The HIL tests' guest side (after the header and lib.sh, see there): one function test_KIND per kind of test, and
# the runner, which runs the tests the header's $TESTS lists, one a line: NAME KIND [ARGS...] (the host's table,
# xtask/src/hil/suite/table.rs). Each test works in its folder $T of the results share and leaves its logs there;
# its function's status is the test's `exit`. A test's failure is left for the host to find.

# test_conformance CAN_CONFIG: the `Device` conformance suite over tau-can against tau-simdev.
test_conformance() {
    start_sim --can "$1" && start_dump || return 1
    "$DRIVER" --can "$1" --interface vcan0 conformance --settle-ms 150 >"$T/driver.log" 2>&1 &
    wait_for $! "$DRIVER_LIMIT_S" "tau-hil-driver conformance"; rc=$?
    stop_dump; stop_sim; tail -n 3 "$T/driver.log"; return $rc
}

# test_hold_loop CAN_CONFIG: a clean hold loop of 1000 cycles.
test_hold_loop() {
    start_sim --can "$1" && start_dump || return 1
    drive_loop "$1" 1000 "$T/report.txt" >"$T/driver.log" 2>&1; rc=$?
    stop_dump; stop_sim; return $rc
}

# test_fault_driver CAN_CONFIG FAULT: the drives' FAULT (tau-simdev --fault) under tau-hil-driver's drifting hold.
test_fault_driver() {
    start_sim --can "$1" --fault "$2" && start_dump || return 1
    drive_loop "$1" "$FAULT_RUN_CYCLES" "$T/report.txt" --stale-cycles-max "$STALE_CYCLES_MAX" --drift-rad-per-s 0.1 \
        >"$T/driver.log" 2>&1; rc=$?
    stop_dump; stop_sim; grep -E "^(mode|fault)" "$T/report.txt"; return $rc
}

# test_fault_taud FAULT RUN_S: the drives' FAULT while taud holds them, for RUN_S simulated seconds.
test_fault_taud() {
    start_sim --can "$TAUD_WALL" --fault "$1" && start_dump || return 1
    start_taud "$TAUD_WALL" --run-seconds "$2"
    wait_taud "$TAUD_LIMIT_S"; rc=$?
    stop_dump; stop_sim; grep "→ fault" "$T/taud.log"; return $rc
}

# test_watchdog: taud holding the drives at rest (no scenario: at the operating point), SIGKILLed after 3 s; the
# drives' watchdog must zero the torque. The host judges simdev.log: the status is 0.
test_watchdog() {
    start_sim --can "$TAUD_WALL" && start_dump || return 0
    start_taud "$TAUD_WALL"
    wait_log "$T/taud.log" "ready → free" && sleep 3
    kill -9 $TD; wait_taud "$STOP_LIMIT_S" 2>/dev/null
    sleep 1.5
    stop_dump; stop_sim; grep "event=watchdog" "$T/simdev.log"; return 0
}

# test_random_flood: taud holding the drives at rest while two cangen flood the bus with random ids, lengths and
# data: extended classic frames, and standard-id CAN FD frames (the classic plan's ids are classic standard
# frames, so no random frame can forge one: see docs/can-protocol.md); then SIGTERM.
test_random_flood() {
    start_sim --can "$TAUD_WALL" && start_dump || return 1
    start_taud "$TAUD_WALL"
    wait_log "$T/taud.log" "ready → free"
    cangen vcan0 -e -g "$RANDOM_FLOOD_GAP_MS" -I r -L r -D r -n "$RANDOM_FLOOD_FRAMES" -i &
    gen1=$!
    cangen vcan0 -f -g "$RANDOM_FLOOD_GAP_MS" -I r -L r -D r -n "$RANDOM_FLOOD_FRAMES" -i &
    gen2=$!
    wait_for $gen1 "$CANGEN_LIMIT_S" cangen; wait_for $gen2 "$CANGEN_LIMIT_S" cangen
    sleep 1
    kill -TERM $TD; wait_taud "$STOP_LIMIT_S"; rc=$?
    stop_dump; stop_sim; tail -n 3 "$T/taud.log"; return $rc
}

# test_taud_stale: taud at the guest period without dilation for $TAUD_RUN_S s, the drives silent from the first
# SYNC. No IPC (as start_taud): the guest's /tmp is the host's, read-only, when the repository lives under /tmp.
test_taud_stale() {
    start_sim --can "$TAUD_CAN" --fault silent@1 && start_dump || return 1
    RUNTIME_DIRECTORY="$(mktemp -d)" "$TAUD" --config "$TAUD_CAN" --no-ipc --run-seconds "$TAUD_RUN_S" --summary-json "$T/summary.json" \
        >"$T/taud.log" 2>&1 &
    TD=$!
    wait_taud "$TAUD_LIMIT_S"; rc=$?
    stop_dump; stop_sim; tail -n 4 "$T/taud.log"; return $rc
}

# test_taud_wall CONFIG: taud against the drives with the wall scenario's hand until the plant ran $WALL_PERIODS
# periods (its trace's lines but the header; at most $WALL_TIMEOUT_S s in polls of 0.5 s) or taud ended by
# itself; then SIGTERM.
test_taud_wall() {
    start_sim --can "$1" --scenario "$WALL_SCENARIO" --trace "$T/trace.csv" && start_dump || return 1
    start_taud "$1"
    poll $((WALL_TIMEOUT_S * 2)) 0.5 "the plant ran fewer than $WALL_PERIODS periods" wall_done
    kill -TERM $TD 2>/dev/null; wait_taud "$STOP_LIMIT_S"; rc=$?
    stop_dump; stop_sim; tail -n 4 "$T/taud.log"; grep "event=steps" "$T/simdev.log" | tail -n 1; return $rc
}

# wall_done: the plant ran $WALL_PERIODS periods (the trace's lines but its header), or taud ended by itself.
wall_done() {
    [ "$(($(wc -l <"$T/trace.csv" 2>/dev/null || echo 1) - 1))" -ge "$WALL_PERIODS" ] || ! kill -0 $TD 2>/dev/null
}

# run_test NAME KIND [ARGS...]: test_KIND ARGS in the folder of test NAME; then stops whatever the test left
# running, repeats its timeouts on the console and writes its status to `exit`.
run_test() {
    name=$1; kind=$2; shift 2
    T="$R/$name"; mkdir -p "$T"; echo "=== hil test $name"
    SIM=; DUMP=; TD=
    "test_$kind" "$@"; rc=$?
    stop_taud; stop_dump; stop_sim
    if [ -s "$T/timeouts.txt" ]; then sed 's/^/timed out: /' "$T/timeouts.txt"; fi
    echo "$rc" >"$T/exit"; echo "=== hil test done, exit $rc"
}

# The rows of $TESTS split at newlines, each row's words at the usual separators (no globbing).
default_ifs=$IFS
IFS='
'
for row in $TESTS; do
    IFS=$default_ifs
    set -f; set -- $row; set +f
    run_test "$@"
done
IFS=$default_ifs
exit 0
