//! The workspace's crate graph against its rules: `cargo metadata` (full resolve) checked by `tau_tests::layering`.
//!
//! The table below is the one in `docs/ARCHITECTURE.md` (Layers): a change to either changes both.
//!
//! Not here: the checker itself and its tests on small graphs (`tests/src/layering.rs`); unused dependencies
//! (`cargo machete` in `cargo xtask test`).

use std::process::Command;

use tau_tests::layering::{DirectOnly, Graph, ProjectDepsOnly, Rules, Unreachable, check};

/// The rules. A crate depends only on project crates of strictly lower layers; layer 6 is the binaries.
const RULES: Rules = Rules {
    layers: &[
        // 0: pure building blocks, no project dependency.
        &["tau-kinematics", "tau-plot", "tau-protocol", "tau-testkit", "tau-control", "tau-ipc"],
        // 1: the device boundary, the model, rendering, the law (on the kinematics).
        &["tau-device", "tau-dynamics", "tau-haptics", "tau-law"],
        // 2: the loop, the CAN device, the configuration, the simulated device.
        &["tau-loop", "tau-can", "tau-config", "tau-sim"],
        // 3: the recording, the control cycle, the design chain.
        &["tau-record", "tau-cycle", "tau-design"],
        // 4: start-up, a configuration into the running cycle and device.
        &["tau-setup"],
        // 5: the co-simulator.
        &["tau-cosim"],
        // 6: binaries.
        &["taud", "tau", "tau-monitor", "tau-simdev", "xtask", "tau-tests"],
    ],
    binaries_independent: true,
    direct_only: &[
        DirectOnly {
            dependency: "socketcan",
            allowed: &["tau-can"],
            why: "sockets are opened in one crate, behind the `Device` trait, so everything else runs without a bus",
        },
        DirectOnly {
            dependency: "iceoryx2",
            allowed: &["tau-ipc"],
            why: "one crate owns the shared-memory services and their payload layouts (docs/ipc.md)",
        },
    ],
    project_deps_only: &[ProjectDepsOnly {
        package: "tau-monitor",
        allowed: &["tau-ipc"],
        why: "the monitor is a client of the daemon's services and links no control or loop code",
    }],
    unreachable: &[
        Unreachable {
            from: "taud",
            to: &["tau-cosim", "tau-plot"],
            why: "the daemon does not link the co-simulator or plotting (offline tools, not the real-time binary)",
        },
        Unreachable {
            from: "tau",
            to: &["iceoryx2", "socketcan", "taud"],
            why: "`tau` is the offline tool: no IPC, no bus, not the daemon",
        },
        Unreachable {
            from: "tau-simdev",
            to: &["tau-cosim"],
            why: "the simulated drives are the plant on a bus (`tau-sim`), not the co-simulator",
        },
    ],
};

fn metadata() -> serde_json::Value {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| env!("CARGO").to_string());
    let manifest = tau_tests::workspace_root().join("Cargo.toml");
    let out = Command::new(&cargo)
        .args(["metadata", "--format-version", "1", "--manifest-path"])
        .arg(&manifest)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {cargo} metadata: {e}"));
    assert!(out.status.success(), "cargo metadata failed: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("cargo metadata prints JSON")
}

#[test]
fn the_crate_graph_keeps_its_rules() {
    let graph = Graph::from_metadata(&metadata()).unwrap();
    for name in ["taud", "tau", "tau-monitor", "tau-ipc", "iceoryx2", "socketcan"] {
        assert!(graph.packages.contains_key(name), "{name} is not in the graph: is the metadata the full resolve?");
    }
    let violations = check(&graph, &RULES);
    let listed: Vec<String> = violations.iter().map(|v| format!("  - {v}")).collect();
    assert!(violations.is_empty(), "{} layering violations:\n{}", violations.len(), listed.join("\n"));
}
