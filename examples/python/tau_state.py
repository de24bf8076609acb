#!/usr/bin/env python3
"""Reads the TAU daemon's state from iceoryx2 shared memory and prints it as JSON lines.

    pip install iceoryx2==0.10.0      # the same version as the Rust crate; other versions do not talk to it
    python3 examples/python/tau_state.py [--instance taud] [--count N] [--check-layout docs/ipc.md]

The ctypes structure below is the layout documented field by field in docs/ipc.md (`tau::State.v1`, 528
bytes); iceoryx2 checks the type name and the size when the service is opened. `--check-layout FILE` compares
every field's offset and size with the documented table and exits non-zero on a difference.
Not here: commands (see crates/tau-ipc for the request layout).
"""

import argparse
import ctypes
import json
import re
import sys

JOINTS = 6
PHASES = ["read", "fk", "collide", "ik", "control", "write", "cycle", "wakeup"]
MODES = ["init", "ready", "free", "contact", "fault", "safe-stop"]


class State(ctypes.Structure):
    """`tau::State.v1`: the loop's state after one cycle (SI units, the unit last in each name)."""

    _fields_ = [
        ("version", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("cycle", ctypes.c_uint64),
        ("t_ns", ctypes.c_uint64),
        ("mode", ctypes.c_uint8),
        ("fault_cause", ctypes.c_uint8),
        ("fault_detail", ctypes.c_uint8),
        ("fk_status", ctypes.c_uint8),
        ("cycle_fn_fault", ctypes.c_uint8),
        ("_pad0", ctypes.c_uint8 * 3),
        ("encoder_counter", ctypes.c_uint32),
        ("fk_iterations", ctypes.c_uint32),
        ("overruns", ctypes.c_uint32),
        ("_pad1", ctypes.c_uint32),
        ("ring_dropped", ctypes.c_uint64),
        ("q_rad", ctypes.c_double * JOINTS),
        ("qd_rad_per_s", ctypes.c_double * JOINTS),
        ("tcp_position_m", ctypes.c_double * 3),
        ("tcp_rpy_rad", ctypes.c_double * 3),
        ("tcp_velocity_m_per_s", ctypes.c_double * 3),
        ("tcp_angular_velocity_rad_per_s", ctypes.c_double * 3),
        ("reference_position_m", ctypes.c_double * 3),
        ("reference_rpy_rad", ctypes.c_double * 3),
        ("q_reference_rad", ctypes.c_double * JOINTS),
        ("torque_request_nm", ctypes.c_double * JOINTS),
        ("torque_nm", ctypes.c_double * JOINTS),
        ("torque_scale", ctypes.c_double),
        ("penetration_m", ctypes.c_double),
        ("force_n", ctypes.c_double * 3),
        ("fk_residual_m", ctypes.c_double),
        ("condition", ctypes.c_double),
        ("phase_ns", ctypes.c_uint32 * len(PHASES)),
    ]

    @staticmethod
    def type_name() -> str:
        return "tau::State.v1"  # must equal the Rust #[type_name]


assert ctypes.sizeof(State) == 528, ctypes.sizeof(State)


def check_layout(doc_path: str) -> list:
    """Differences between State and the `<!-- layout: State -->` table of docs/ipc.md."""
    text = open(doc_path, encoding="utf-8").read()
    table = text.split("<!-- layout: State -->", 1)[1].strip().splitlines()
    rows = []
    for line in table[2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows.append((int(cells[0]), int(cells[1]), cells[2].strip("`")))
    ours = [(getattr(State, n).offset, getattr(State, n).size, n) for n, _ in State._fields_]
    problems = [f"doc {d} != python {p}" for d, p in zip(rows, ours) if d != p]
    if len(rows) != len(ours):
        problems.append(f"doc has {len(rows)} fields, python {len(ours)}")
    total = re.search(r"Total (\d+) bytes\.", text.split("<!-- layout: State -->", 1)[1])
    if not total or int(total.group(1)) != ctypes.sizeof(State):
        problems.append(f"documented total {total and total.group(1)} != {ctypes.sizeof(State)}")
    return problems


def as_dict(s: State) -> dict:
    return {
        "cycle": s.cycle,
        "t_ns": s.t_ns,
        "mode": MODES[s.mode] if s.mode < len(MODES) else f"unknown {s.mode}",
        "fault_cause": s.fault_cause,
        "contact": bool(s.flags & 2),
        "q_rad": list(s.q_rad),
        "tcp_position_m": list(s.tcp_position_m),
        "torque_nm": list(s.torque_nm),
        "penetration_m": s.penetration_m,
        "force_n": list(s.force_n),
        "ring_dropped": s.ring_dropped,
        "phase_ns": dict(zip(PHASES, s.phase_ns)),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--instance", default="taud", help="the daemon's instance (service prefix)")
    ap.add_argument("--count", type=int, default=0, help="stop after N states (0: run until Ctrl-C)")
    ap.add_argument("--timeout-s", type=float, default=30.0, help="give up waiting for the daemon after this")
    ap.add_argument("--check-layout", metavar="DOC", help="compare the layout with docs/ipc.md and exit")
    args = ap.parse_args()
    if args.check_layout:
        problems = check_layout(args.check_layout)
        for p in problems:
            print(p, file=sys.stderr)
        return 1 if problems else 0

    import time

    import iceoryx2 as iox2

    iox2.set_log_level(iox2.LogLevel.Warn)
    # iceoryx2's own removal of dead nodes walks every service a dead node used, and any local user can scribble
    # on those segments: one damaged service in the root made every node creation abort (docs/ipc.md, "Dead
    # processes"). The daemon's gateway and the Rust clients remove this instance's dead nodes instead.
    config = iox2.config.global_config()
    config.global_cfg.node.cleanup_dead_nodes_on_creation = False
    config.global_cfg.node.cleanup_dead_nodes_on_destruction = False
    config.global_cfg.service.cleanup_dead_nodes_on_open = False
    node = (
        iox2.NodeBuilder.new()
        .config(config)
        .name(iox2.NodeName.new("tau-python-reader"))
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )
    name = iox2.ServiceName.new(f"{args.instance}/state")
    deadline = time.monotonic() + args.timeout_s
    while True:  # the daemon creates the service; a client only opens it
        try:
            service = node.service_builder(name).publish_subscribe(State).open()
            break
        except Exception as e:  # DoesNotExist until the daemon is up
            if time.monotonic() > deadline:
                print(f"no daemon: {name} could not be opened ({e})", file=sys.stderr)
                return 2
            time.sleep(0.1)
    subscriber = service.subscriber_builder().buffer_size(64).create()
    printed = 0
    while args.count == 0 or printed < args.count:
        node.wait(iox2.Duration.from_millis(2))
        while (sample := subscriber.receive()) is not None:
            state = State.from_buffer_copy(bytes(sample.payload().contents))  # copy out of shared memory
            sample.delete()
            print(json.dumps(as_dict(state)), flush=True)
            printed += 1
            if args.count and printed >= args.count:
                break
    return 0


if __name__ == "__main__":
    sys.exit(main())
