//! The daemon's sections (`[rt]`, `[safety]`, `[device]`, `[[wall]]`): defaults, overrides, and every rejection
//! with the file, line and key it names. The shipped file's own sections are checked by `invalid.rs`'s fixtures.
//!
//! Not here: what the daemon does with them (`taud`'s tests).

use std::path::{Path, PathBuf};

use tau_config::{Config, DaemonSettings, DeviceSettings, SimDeviceSettings};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The shipped configuration without its daemon sections (they are appended by each case).
fn base() -> String {
    let text = std::fs::read_to_string(repo().join("config/tau.toml")).unwrap();
    let cut = text.find("\n[rt]").unwrap_or(text.len());
    text[..cut].to_string() + "\n"
}

fn parse(extra: &str) -> Result<Config, String> {
    Config::parse(&format!("{}{extra}", base()), Path::new("/etc/taud/t.toml")).map_err(|e| e.to_string())
}

#[test]
fn every_daemon_key_is_optional_with_the_documented_defaults() {
    let c = parse("").unwrap();
    assert_eq!(c.daemon, DaemonSettings::default());
    assert_eq!(c.daemon.device, DeviceSettings::Sim(SimDeviceSettings::default()), "the in-process sim by default");
}

#[test]
fn overrides_are_taken_and_paths_resolved_against_the_file() {
    let c = parse(
        "[rt]\npriority = 70\ncpu = 1\nrequired = false\n[safety]\nauto_arm = true\nsoft_start_s = 0.2\n\
         [device]\nkind = \"sim\"\n[device.sim]\nscenario = \"scenarios/x.toml\"\ncounts_per_rev = 4096\nsubsteps = 5\n\
         transport_delay = false\n[[wall]]\npoint_offset_m = [-0.01, 0, 0]\nnormal = [2, 0, 0]\n",
    )
    .unwrap();
    let d = &c.daemon;
    assert_eq!((d.rt.priority, d.rt.cpu, d.rt.required), (70, Some(1), false));
    assert_eq!((d.safety.auto_arm, d.safety.soft_start_s), (true, 0.2));
    let DeviceSettings::Sim(s) = &d.device else { panic!("kind = \"sim\" is the sim") };
    assert_eq!(s.scenario.as_deref(), Some(Path::new("/etc/taud/scenarios/x.toml")));
    assert_eq!(
        (s.counts_per_rev, s.substeps, s.transport_delay, s.quantization),
        (Some(4096.0), Some(5), Some(false), None)
    );
    assert_eq!(d.walls.len(), 1);
    assert_eq!(d.walls[0].normal, [2.0, 0.0, 0.0]);
}

/// Every rejection, with the message it must give: line (counted from the appended text), key and what is allowed.
#[test]
fn rejections_name_file_line_and_key() {
    let base_lines = base().lines().count();
    for (extra, line, expected) in [
        ("[rt]\npriority = 99\n", 2, "`rt.priority`: 99 is out of range; allowed 1 ..= 98"),
        ("[rt]\nring_capacity = 8\n", 2, "`rt.ring_capacity`: 8 is out of range; allowed 16 ..= 1048576"),
        ("[rt]\nprioity = 80\n", 2, "`rt.prioity`: unknown field `prioity`"),
        ("[rt]\npriority = \"high\"\n", 2, "`rt.priority`: invalid type: string \"high\", expected u64"),
        (
            "[rt]\nstack_bytes = 131072\nprefault_stack_bytes = 131072\n",
            3,
            "`rt.prefault_stack_bytes`: 131072 leaves less than 64 KiB",
        ),
        (
            "[safety]\njoint_velocity_rad_per_s_max = [1, 1, 0, 1, 1, 1]\n",
            2,
            "`safety.joint_velocity_rad_per_s_max`: joint 3: 0 is not allowed; must be > 0",
        ),
        (
            "[safety]\njoint_rad_min = [0, 0, 0, 0, 0, 0]\njoint_rad_max = [1, 1, 1, -1, 1, 1]\n",
            3,
            "`safety.joint_rad_max`: joint 4: the maximum -1 rad is not above the minimum 0 rad",
        ),
        ("[safety]\njoint_rad_max = [1, 1, 1]\n", 2, "`safety.joint_rad_max`: expected 6 numbers, got 3"),
        (
            "[safety]\njoint_velocity_rad_per_s_max = [1, 1, 1, 1, 1, 1, \"junk\"]\n",
            2,
            "`safety.joint_velocity_rad_per_s_max`: expected 6 numbers, got 7",
        ),
        ("[safety]\ntcp_velocity_m_per_s_max = -1e300\n", 2, "-1e300 is not allowed; must be > 0"),
        ("[safety]\nsoft_start_s = nan\n", 2, "`safety.soft_start_s`: NaN is not allowed; must be in 0 ..= 60"),
        ("[safety]\noverruns_max = 65\n", 2, "`safety.overruns_max`: 65 is out of range; allowed 1 ..= 64"),
        (
            "[safety]\noverruns_max = 10\noverrun_window_cycles = 5\n",
            3,
            "`safety.overrun_window_cycles`: 5 is out of range; allowed 10 ..= 10000000",
        ),
        ("[safety]\nworkspace_margin_m = -0.1\n", 2, "`safety.workspace_margin_m`: -0.1 is not allowed; must be >= 0"),
        ("[device]\nkind = \"can\"\n", 2, "`device.kind`: \"can\" needs a [device.can] table"),
        ("[device]\nkind = \"usb\"\n", 2, "unknown variant `usb`, expected `sim` or `can`"),
        ("[device.can]\ninterface = \"can0\"\n", 1, "missing field `bus`"),
        ("[device.sim]\nsubsteps = 0\n", 2, "`device.sim.substeps`: 0 is out of range; allowed 1 ..= 1000"),
        ("[device.sim]\ncounts_per_rev = -1\n", 2, "`device.sim.counts_per_rev`: -1 is not allowed; must be > 0"),
        ("[device.sim]\nscenaro = \"x\"\n", 2, "`device.sim.scenaro`: unknown field `scenaro`"),
        (
            "[[wall]]\npoint_offset_m = [0, 0, 0]\nnormal = [0, 0, 0]\n",
            3,
            "`wall[1].normal`: must be a finite, non-zero vector",
        ),
        (
            "[[wall]]\npoint_offset_m = [0, 0, 0]\nnormal = [0, 1e-10, 0]\n",
            3,
            "`wall[1].normal`: its length 1e-10 is too short to give a direction; give a length between 1e-9 and 1e150",
        ),
        (
            "[[wall]]\npoint_offset_m = [0, 0, 0]\nnormal = [nan, 1, 0]\n",
            3,
            "`wall[1].normal`: must be a finite, non-zero vector",
        ),
        (
            "[[wall]]\npoint_offset_m = [0, 0, 0]\nnormal = [1e200, 0, 0]\n",
            3,
            "`wall[1].normal`: its length 1e200 is too long; give a length between 1e-9 and 1e150",
        ),
        (
            "[[wall]]\npoint_offset_m = [0, 0, 0]\nnormal = [0, 0, 1, 0]\n",
            3,
            "`wall[1].normal`: expected 3 numbers, got 4",
        ),
    ] {
        let got = parse(extra).expect_err(extra);
        let at = format!("/etc/taud/t.toml:{}:", base_lines + line);
        assert!(
            got.starts_with(&at) && got.contains(expected),
            "{extra:?}\n  got:      {got}\n  expected: {at}… {expected}"
        );
    }
}

/// The `[device.can]` table of the shipped classic plan (from `[device.can]` to the end of its axes).
fn can_table() -> String {
    let text = std::fs::read_to_string(repo().join("config/can-classic.toml")).unwrap();
    let at = text.find("\n[device.can]").unwrap() + 1;
    let end = text[at..].find("\n# Virtual walls").map_or(text.len(), |e| at + e);
    text[at..end].to_string()
}

#[test]
fn kind_can_embeds_the_protocol_schema_and_computes_the_bus_load() {
    let c = parse(&format!("[device]\nkind = \"can\"\n{}", can_table())).unwrap();
    let DeviceSettings::Can(can) = &c.daemon.device else { panic!("kind = \"can\" is the CAN device") };
    assert_eq!(can.interface, "can0");
    let load = can.plan.bus_load();
    assert_eq!(load.frames_per_cycle(), 5, "SYNC + 2 torque + 2 encoder frames");
    assert!(load.fraction() < can.bus_load_budget && can.bus_load_budget == 0.7);
}

#[test]
fn kind_can_rejections_name_file_line_and_key() {
    let base_lines = base().lines().count();
    let table = can_table();
    let line_of = |text: &str, key: &str| text.lines().position(|l| l.starts_with(key)).unwrap() + 1;
    let cases = [
        // Over the budget: the plan's load and the budget printed, at the budget's line.
        (
            table.replacen("bus_load_budget_pct = 70.0", "bus_load_budget_pct = 50.0", 1),
            "bus_load_budget_pct",
            "`device.can.bus_load_budget_pct`: the plan's worst-case bus load is 58.5 % (5 frames",
        ),
        (
            table.replacen("period_s = 0.001 ", "period_s = 0.002 ", 1),
            "period_s",
            "`device.can.period_s`: 0.002 s differs from [control] period_s = 0.001 s",
        ),
        (table.replacen("torque_ids = [0x201, 0x202]", "torque_ids = [0x201, 0x181]", 1), "torque_ids", "0x181"),
        (table.replacen("bus = \"classic\"", "bus = \"clasic\"", 1), "bus =", "`device.can.bus`: unknown variant"),
    ];
    for (t, key, expected) in cases {
        let extra = format!("[device]\nkind = \"can\"\n{t}");
        let got = parse(&extra).expect_err(&extra);
        let at = format!("/etc/taud/t.toml:{}:", base_lines + 2 + line_of(&t, key));
        assert!(
            got.starts_with(&at) && got.contains(expected),
            "{key}\n  got:      {got}\n  expected: {at}… {expected}"
        );
    }
    let sim_keys = format!("[device]\nkind = \"can\"\n[device.sim]\nsubsteps = 5\n{table}");
    let got = parse(&sim_keys).unwrap_err();
    assert!(got.contains("`device.sim`: [device.sim] keys are given but kind = \"can\""), "{got}");
}
