# The HIL guest script's helpers: starting and stopping tau-simdev, candump and taud, and bounded waits.
# `cargo xtask hil` (xtask/src/hil/suite/script.rs) runs, in the guest's chroot under the host's /bin/sh (dash;
# keep to POSIX sh, busybox sh runs it too): a header of parameters it writes, then this file, then tests.sh.
#
# Every wait is bounded: a poll (poll, and stop_dump's loop) by its count of polls, a wait for a process by
# wait_for, which SIGKILLs the process past its limit. A wait that gives up appends a line to the test's
# timeouts.txt, which the host puts in the test's report; it does not decide the verdict (the host's checks do).

set -u
R="$TAU_HIL_RESULTS"

# The longest a test's processes may run before wait_for SIGKILLs them (s of guest wall time). The guest is
# emulated, so these are several times what the runs take there.
DRIVER_LIMIT_S=300   # tau-hil-driver: the conformance suite, a hold loop of up to 1000 cycles
TAUD_LIMIT_S=300     # a taud run that ends by itself (--run-seconds)
CANGEN_LIMIT_S=120   # one cangen of random-flood (1000 frames 20 ms apart: 20 s)
STOP_LIMIT_S=60      # a process asked to stop (SIGTERM, SIGKILL)

# timed_out WHAT...: notes in the test's report that a wait gave up.
timed_out() { echo "$*" >>"$T/timeouts.txt"; }

# poll TRIES INTERVAL_S WHAT CMD...: until CMD succeeds, at most TRIES tries INTERVAL_S s apart; then notes that
# WHAT timed out and returns 1.
poll() {
    p_tries=$1; p_s=$2; p_what=$3; shift 3
    p_i=0
    until "$@"; do
        p_i=$((p_i + 1))
        if [ "$p_i" -ge "$p_tries" ]; then timed_out "$p_what ($p_tries polls of $p_s s)"; return 1; fi
        sleep "$p_s"
    done
}

# wait_for PID LIMIT_S WHAT: waits for the background process PID and returns its status; if it still runs after
# LIMIT_S s, a guard SIGKILLs it (status 137) and notes the timeout. The guard, stopped when PID ends, stops its
# sleep too: nothing is left behind.
wait_for() {
    (
        wf_sleep=
        trap 'kill ${wf_sleep:-} 2>/dev/null; exit 0' TERM
        sleep "$2" & wf_sleep=$!
        wait $wf_sleep
        if kill -0 "$1" 2>/dev/null; then timed_out "$3: still running after $2 s, killed"; kill -9 "$1"; fi
    ) &
    wf_guard=$!
    wait "$1"; wf_rc=$?
    kill "$wf_guard" 2>/dev/null; wait "$wf_guard" 2>/dev/null
    return $wf_rc
}

# start_dump: candump -L of vcan0 into the test's candump.log, in the background (pid in $DUMP); returns once its
# socket is open (at most 200 polls of 0.05 s).
start_dump() {
    candump -L vcan0 >"$T/candump.log" &
    DUMP=$!
    poll 200 0.05 "candump never opened its socket" dump_open
}
dump_open() { ls -l /proc/$DUMP/fd 2>/dev/null | grep -q socket; }
# stop_dump: candump in the emulated guest can lag the bus by seconds after a fast loop: waits until its log stops
# growing (0.3 s without a new byte, at most 100 polls: 30 s), then stops it (SIGTERM: it flushes).
stop_dump() {
    [ -n "$DUMP" ] || return 0
    n=-1; i=0
    while [ "$(wc -c <"$T/candump.log")" != "$n" ]; do
        if [ "$i" -ge 100 ]; then timed_out "candump.log still growing after 100 polls of 0.3 s: stopped"; break; fi
        n=$(wc -c <"$T/candump.log"); i=$((i + 1)); sleep 0.3
    done
    kill $DUMP 2>/dev/null; wait_for $DUMP "$STOP_LIMIT_S" candump 2>/dev/null
    DUMP=
}

# start_sim ARGS...: tau-simdev on vcan0 in lockstep with the guest's drive watchdog, in the background (pid in
# $SIM), its log in the test's simdev.log; returns once it has started (at most 600 polls of 0.05 s).
start_sim() {
    "$SIMDEV" --interface vcan0 --lockstep --watchdog-s "$WATCHDOG_S" "$@" >"$T/simdev.log" 2>&1 &
    SIM=$!
    poll 600 0.05 "tau-simdev did not start" grep -qs "tau-simdev: start" "$T/simdev.log" && return 0
    cat "$T/simdev.log"; return 1
}
stop_sim() {
    [ -n "$SIM" ] || return 0
    kill $SIM 2>/dev/null; wait_for $SIM "$STOP_LIMIT_S" tau-simdev 2>/dev/null
    SIM=
}

# start_taud CONFIG [ARGS...]: taud over vcan with the guest's time dilation, in the background (pid in $TD).
# No IPC: not under test here, and iceoryx2's /tmp root is read-only in the guest when the repository is under /tmp.
start_taud() {
    c=$1; shift
    # A runtime directory of its own (0700): a fault the previous test latched must not carry over.
    RUNTIME_DIRECTORY="$(mktemp -d)" "$TAUD" --config "$c" --no-ipc --time-dilation "$DILATION" --summary-json "$T/summary.json" "$@" \
        >"$T/taud.log" 2>&1 &
    TD=$!
}
# wait_taud LIMIT_S: waits for taud (at most LIMIT_S s) and returns its status.
wait_taud() {
    wait_for $TD "$1" taud; wt_rc=$?
    TD=
    return $wt_rc
}
# stop_taud: SIGTERM to a taud the test left running, and waits for it.
stop_taud() {
    [ -n "$TD" ] || return 0
    kill -TERM $TD 2>/dev/null; wait_taud "$STOP_LIMIT_S" 2>/dev/null
}

# wait_log FILE TEXT: until FILE has TEXT (at most 1200 polls of 0.05 s: 60 s).
wait_log() { poll 1200 0.05 "never in $1: $2" grep -qs "$2" "$1"; }

# tau-hil-driver's hold loop, which waits for each answer: drive_loop CAN_CONFIG CYCLES REPORT [ARGS...] runs it
# and returns its status.
LOOP_ARGS="--interface vcan0 run --answer-timeout-ms 250"
drive_loop() {
    can=$1; cycles=$2; report=$3; shift 3
    "$DRIVER" --can "$can" $LOOP_ARGS --cycles "$cycles" --report "$report" "$@" &
    wait_for $! "$DRIVER_LIMIT_S" "tau-hil-driver run"
}
