//! `tau replay` as a user runs it on a recording of the daemon (made in-process with `taud::daemon::run`, the
//! simulated device pushing against the wall, `--record`): bit-identical → exit 0 and the JSON says so; one
//! recorded torque changed by one ulp → exit 1 naming the cycle and the joint; a recording with a frame missing
//! → exit 2 naming where; another configuration → exit 2 naming the hash; a recording cut (a killed daemon:
//! inside its last frame, at a frame boundary without the footer, or after the header) → exit 2 saying so, the
//! frames before the cut replayed; a recording of the older format without a footer → replays with a warning
//! that a cut cannot be detected in it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use tau_record::{FOOTER_BYTES, FRAME_BYTES, Frame, HEADER_BYTES};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The repository's configuration with the daemon tables of a short unprivileged run, in `dir`.
fn config(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(repo().join("config/tau.toml")).unwrap();
    let cut = text.find("\n[rt]").expect("[rt] table");
    let config = repo().join("config");
    let text = text[..cut + 1].replacen(
        "gain_file = \"gains.json\"",
        &format!("gain_file = {:?}", config.join("gains.json")),
        1,
    ) + &format!(
        "[rt]\nrequired = false\n[safety]\nauto_arm = true\nstill_cycles = 20\nsoft_start_s = 0.1\noverruns_max = 64\noverrun_window_cycles = 64\n\
             [device]\nkind = \"sim\"\n\
             [device.sim]\nscenario = {:?}\n[ipc]\nenabled = false\n",
        config.join("scenarios/wall-push-10n.toml")
    );
    let path = dir.join("tau.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn tau(args: &[&Path]) -> (Output, serde_json::Value) {
    let out = Command::new(env!("CARGO_BIN_EXE_tau")).arg("replay").args(args).output().unwrap();
    let json = serde_json::from_slice(&out.stdout).unwrap_or(serde_json::Value::Null);
    (out, json)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn a_recorded_run_replays_bit_identical_and_every_damage_is_named() {
    let dir = std::env::temp_dir().join(format!("tau-replay-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let cfg_path = config(&dir);
    let rec = dir.join("run.taurec");
    let cfg = tau_setup::DaemonConfig::load(&cfg_path).unwrap();
    let opts = taud::daemon::RunOptions { run_seconds: Some(2.0), record: Some(rec.clone()), ..Default::default() };
    let run = taud::daemon::run(&cfg, &opts, std::sync::Arc::new(tau_loop::Link::new())).expect("the daemon runs");
    let report = run.record.expect("recorded");
    assert_eq!((report.frames, report.dropped), (run.cycles, 0));
    assert!(
        run.supervisor.transitions.iter().any(|(_, m)| m.to_string() == "contact"),
        "the hand pushed into the wall"
    );

    // As recorded.
    let (out, json) = tau(&[&rec, Path::new("--config"), &cfg_path]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    assert_eq!(json["bit_identical"], true);
    assert_eq!(json["cycles"].as_u64(), Some(run.cycles));
    assert!(json["torque_cycles"].as_u64().unwrap() > run.cycles / 2, "{json}");

    // One torque one ulp off, in a contact cycle: the replay names that cycle and joint.
    let bytes = std::fs::read(&rec).unwrap();
    let k = 1500usize;
    let at = HEADER_BYTES + k * FRAME_BYTES;
    let mut frame = Frame::decode(bytes[at..at + FRAME_BYTES].try_into().unwrap(), k as u64, at as u64).unwrap();
    assert_ne!(frame.torque_nm[2], 0.0, "cycle {} applies torque", frame.cycle);
    frame.torque_nm[2] = f64::from_bits(frame.torque_nm[2].to_bits() + 1);
    let mut tampered = bytes.clone();
    tampered[at..at + FRAME_BYTES].copy_from_slice(&frame.encode());
    let changed = dir.join("changed.taurec");
    std::fs::write(&changed, &tampered).unwrap();
    let (out, json) = tau(&[&changed, Path::new("--config"), &cfg_path]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert_eq!(json["bit_identical"], false);
    assert_eq!(json["first_difference"]["cycle"].as_u64(), Some(frame.cycle));
    assert_eq!(json["first_difference"]["field"], "torque_nm[2]");
    assert!(stderr(&out).contains(&format!("at cycle {}: torque_nm[2] recorded", frame.cycle)), "{}", stderr(&out));

    // A frame missing in the middle.
    let mut gap = bytes.clone();
    gap.drain(at..at + FRAME_BYTES);
    let gapped = dir.join("gap.taurec");
    std::fs::write(&gapped, &gap).unwrap();
    let (out, _) = tau(&[&gapped, Path::new("--config"), &cfg_path]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains(&format!("frame {k} is cycle {}, expected cycle {}", k + 2, k + 1)),
        "{}",
        stderr(&out)
    );

    // Another configuration (one weight changed).
    let other = dir.join("other.toml");
    let text = std::fs::read_to_string(&cfg_path).unwrap().replacen("soft_start_s = 0.1", "soft_start_s = 0.2", 1);
    std::fs::write(&other, text).unwrap();
    let (out, _) = tau(&[&rec, Path::new("--config"), &other]);
    assert_eq!(out.status.code(), Some(2));
    assert!(stderr(&out).contains("recorded with another configuration"), "{}", stderr(&out));

    // Complete: no warning, nothing cut.
    let (out, json) = tau(&[&rec, Path::new("--config"), &cfg_path]);
    assert!(!stderr(&out).contains("warning"), "{}", stderr(&out));
    assert_eq!(json["truncated"], serde_json::Value::Null);

    // Cut inside the last frame, as a SIGKILLed daemon leaves it: the frames before it replay, and exit 2.
    let frames_end = HEADER_BYTES + run.cycles as usize * FRAME_BYTES;
    assert_eq!(bytes.len(), frames_end + FOOTER_BYTES, "the recording closes with its footer");
    let cut = dir.join("cut.taurec");
    std::fs::write(&cut, &bytes[..frames_end - 100]).unwrap();
    let (out, json) = tau(&[&cut, Path::new("--config"), &cfg_path]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert_eq!((json["cycles"].as_u64(), json["bit_identical"].as_bool()), (Some(run.cycles - 1), Some(true)));
    assert!(json["truncated"].as_str().unwrap().contains("is cut off"), "{json}");
    assert!(
        stderr(&out).contains(&format!("the {} cycles before the cut replay bit-identical", run.cycles - 1)),
        "{}",
        stderr(&out)
    );

    // Cut at a frame boundary (every frame whole, no footer): reported, not called complete.
    let boundary = dir.join("boundary.taurec");
    let k = run.cycles as usize - 10;
    std::fs::write(&boundary, &bytes[..HEADER_BYTES + k * FRAME_BYTES]).unwrap();
    let (out, json) = tau(&[&boundary, Path::new("--config"), &cfg_path]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert_eq!(json["cycles"].as_u64(), Some(k as u64));
    assert!(
        stderr(&out).contains(&format!(
            "boundary.taurec: recording: ends after {k} frames (byte offset {}) without its footer: the recording \
             was cut there",
            HEADER_BYTES + k * FRAME_BYTES
        )),
        "{}",
        stderr(&out)
    );

    // Only the header (the daemon killed before its first cycle was written).
    let header_only = dir.join("header-only.taurec");
    std::fs::write(&header_only, &bytes[..HEADER_BYTES]).unwrap();
    let (out, json) = tau(&[&header_only, Path::new("--config"), &cfg_path]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert_eq!(json["cycles"].as_u64(), Some(0));
    assert!(stderr(&out).contains("ends after 0 frames"), "{}", stderr(&out));

    // Under time dilation (an emulated host): the soft start is N times longer on the wall clock, and the
    // replay, told N by the header, ramps alike.
    let slow = dir.join("slow.taurec");
    let opts = taud::daemon::RunOptions {
        run_seconds: Some(0.3),
        time_dilation: 3,
        record: Some(slow.clone()),
        ..Default::default()
    };
    let run = taud::daemon::run(&cfg, &opts, std::sync::Arc::new(tau_loop::Link::new())).expect("the daemon runs");
    let (out, json) = tau(&[&slow, Path::new("--config"), &cfg_path]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    assert_eq!((json["bit_identical"].as_bool(), json["cycles"].as_u64()), (Some(true), Some(run.cycles)));
    assert!(json["torque_cycles"].as_u64().unwrap() > 200, "{json}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A recording made by the daemon before its start-up moved into `tau-setup` (commit 9bb6b29: `taud --config
/// tests/fixtures/replay-1/tau.toml --run-seconds 1.2 --auto-arm --no-ipc --record run.taurec`, the wall-push
/// scenario, Contact from cycle 272) replays through today's build path bit-identical in free space, and differs
/// from the first contact cycle on: contact now begins at 30 µm instead of 0.1 mm (cycle 269 of this approach)
/// and the contact torque is projected onto the wall's normal (the cycle's numerics changed there on purpose,
/// and only there). The fixture keeps its own copies of the configuration,
/// gain file and scenario (the recording's hash covers their bytes), so a change to `config/` does not
/// invalidate it; a change of the recording format or of the free-space numerics does.
#[test]
fn a_recording_made_before_the_start_up_crate_replays_bit_identical_until_contact() {
    let fixture = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/replay-1");
    let (out, json) = tau(&[&fixture.join("run.taurec"), Path::new("--config"), &fixture.join("tau.toml")]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert_eq!(json["bit_identical"], false, "{json}");
    assert_eq!(json["first_difference"]["cycle"].as_u64(), Some(269), "{json}");
    let err = stderr(&out);
    assert!(
        err.contains("replay differs from the recording at cycle 269") && err.contains("after 268 identical cycles"),
        "{err}"
    );
    // Format version 2 has no footer: replayed, with the warning that a cut there cannot be detected.
    assert!(err.starts_with("tau: warning: "), "{err}");
    assert!(
        err.contains(
            "run.taurec: format version 2 has no footer, so a recording cut at a frame boundary cannot be told from \
             a complete one"
        ),
        "{err}"
    );
    assert!(json["warning"].as_str().unwrap().contains("format version 2 has no footer"), "{json}");
}
