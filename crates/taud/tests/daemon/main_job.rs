//! The main job: the hand brings the tool into the wall and pushes (config/tau.toml's scenario). In-process (the
//! rig: the device and cycle `taud` builds, deterministic) it is compared with the co-simulation of the same
//! scenario; as the binary (≥ 5 s, then SIGTERM) it reaches Contact and ends with exit code 0, the device
//! disabled and a zero torque command (its `--summary-json`).
//!
//! Not here: the fault causes (`faults.rs`).

use std::process::Command;
use std::time::Duration;

use tau_loop::Mode;
use tau_setup::{Scenario, Setup, SimPlan};

use crate::rig::Rig;

/// Penetration tolerance daemon vs co-simulation (m), over the contact phase of the scenario. Both run the same
/// cycle on the same plant, in-process and deterministic: they agree to 4.3e-15 m (max) and 1.5e-15 m (mean) today,
/// rounding in the order the two sides sum the plant's inputs. 1 nm is six orders above that and four below an
/// encoder count (6.5 µm at the tool): any difference in what the daemon computes shows (a tolerance of a few
/// counts passed a daemon that differed from the co-simulation by that much).
const PENETRATION_TOLERANCE_M: f64 = 1e-9;
/// Mean |difference| tolerance (m).
const PENETRATION_MEAN_TOLERANCE_M: f64 = 1e-10;
/// The binary's last second in contact against the co-simulation's steady push (m). Not the same quantity, so
/// not the in-process bound: the daemon's contact window averages its own penetration estimate (forward
/// kinematics of the quantized encoders, clamped at zero outside the wall), the co-simulation the true plant's
/// signed penetration, whose mean the integral drives to zero; the clamp keeps the positive half of the
/// count-level limit cycle (a fresh-clone CI run: 4.77 µm against 0.72 µm). Two encoder counts at the tool (6.5 µm
/// each) pass that and fail a daemon that does not hold the wall where the co-simulation does.
const BINARY_PENETRATION_TOLERANCE_M: f64 = 13e-6;
/// Deepest penetration while the daemon holds the 10 N push for 4 s more (m): 16 µm today (the count-level limit
/// cycle on top of a zero mean); 25 µm is under four counts.
const HOLDING_PENETRATION_MAX_M: f64 = 25e-6;

#[test]
fn the_daemons_loop_matches_the_cosimulation_of_its_scenario() {
    let config = crate::repo_config();
    let setup = Setup::load(&config).expect("setup");
    let scenario = Scenario::load(&config.parent().unwrap().join("scenarios/wall-push-10n.toml")).unwrap();
    let run = tau_cosim::run(&setup, &scenario, None).expect("cosim runs");
    assert!(run.diverged_at_s.is_none());
    let mut rig = Rig::new(&config);
    // The simulated user holds the tool until the loop takes it (auto_arm after the stillness check); the
    // scenario's clock starts with the first torque, as the co-simulation's does at its sample 0.
    let taken = rig.take();
    let (mut worst, mut sum, mut n, mut contact_at) = (0.0_f64, 0.0, 0, None);
    for sample in &run.samples[1..] {
        // The daemon sees the plant after k periods of torque, as the co-simulation's sample k does.
        let t_s = rig.dev.sim.plant().time_s();
        assert!((t_s - sample.t_s).abs() < 1e-9, "plant at {t_s} s, co-simulation sample at {} s", sample.t_s);
        let truth = SimPlan::true_penetration_m(&rig.dev.sim, &rig.walls).unwrap();
        let r = rig.step();
        if contact_at.is_none() && rig.core.mode() == Mode::Contact {
            contact_at = Some(r.cycle - taken);
        }
        // From the contact's settling to the end of the scenario (the push at 0.6 s included).
        if sample.t_s >= 0.4 {
            let d = (truth - sample.penetration_m.unwrap()).abs();
            worst = worst.max(d);
            sum += d;
            n += 1;
        }
    }
    eprintln!(
        "taken at cycle {taken}, contact {contact_at:?} cycles later; penetration daemon vs cosim: max {worst:e} m, mean {:e} m",
        sum / n as f64
    );
    assert!(contact_at.is_some_and(|c| c < 500), "reaches Contact: {contact_at:?}");
    // The daemon keeps holding the 10 N push for 4 s more: no fault, the penetration within a few counts.
    let mut deepest = 0.0_f64;
    for _ in 0..4000 {
        rig.step();
        assert_eq!(rig.core.mode(), Mode::Contact, "still in contact");
        deepest = deepest.max(SimPlan::true_penetration_m(&rig.dev.sim, &rig.walls).unwrap());
    }
    eprintln!("held 4 s more: deepest penetration {deepest:e} m");
    assert!(deepest < HOLDING_PENETRATION_MAX_M, "deepest penetration {deepest} m while holding");
    assert!(
        worst <= PENETRATION_TOLERANCE_M && sum / n as f64 <= PENETRATION_MEAN_TOLERANCE_M,
        "{worst} / {}",
        sum / n as f64
    );
}

#[test]
fn the_binary_reaches_contact_and_ends_on_sigterm_with_zero_torque() {
    let dir = crate::temp_dir("main-job");
    let text = std::fs::read_to_string(crate::repo_config()).unwrap();
    let scenario = crate::repo_config().parent().unwrap().join("scenarios/wall-push-10n.toml");
    let gains = crate::repo_config().parent().unwrap().join("gains.json");
    let runnable = text
        .replacen("\nrequired = true ", "\nrequired = false", 1)
        .replacen("\nauto_arm = false ", "\nauto_arm = true  ", 1)
        .replacen(
            "scenario = \"scenarios/wall-push-10n.toml\"",
            &format!("scenario = {:?}", scenario.display().to_string()),
            1,
        )
        .replacen("gain_file = \"gains.json\"", &format!("gain_file = {:?}", gains.display().to_string()), 1);
    let path = dir.join("tau.toml");
    std::fs::write(&path, runnable).unwrap();
    let summary = dir.join("summary.json");
    let mut child = Command::new(env!("CARGO_BIN_EXE_taud"))
        .args(["--config", path.to_str().unwrap(), "--summary-json", summary.to_str().unwrap()])
        .env("RUST_LOG", "info")
        .env("RUNTIME_DIRECTORY", crate::private_runtime_dir())
        .env_remove("NOTIFY_SOCKET")
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Stopped after two whole seconds in contact by its own log (`contact: … contact 100 % of the second`), at
    // least 5.5 s after the start: a slow start on a loaded machine must not leave the approach in the last
    // second the summary measures.
    let (tx, rx) = std::sync::mpsc::channel::<String>();
    let err = child.stderr.take().unwrap();
    std::thread::spawn(move || {
        use std::io::BufRead;
        for line in std::io::BufReader::new(err).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let started = std::time::Instant::now();
    let mut in_contact = 0;
    while in_contact < 2 || started.elapsed() < Duration::from_millis(5_500) {
        assert!(started.elapsed() < Duration::from_secs(40), "two seconds in contact within 40 s: {in_contact}");
        if rx.recv_timeout(Duration::from_millis(100)).is_ok_and(|l| l.contains("contact 100 % of the second")) {
            in_contact += 1;
        }
    }
    assert!(Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap().success());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(0));
    let s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    assert!(s["cycles"].as_u64().unwrap() >= 5_000, "{s}");
    let modes: Vec<&str> = s["transitions"].as_array().unwrap().iter().map(|t| t[1].as_str().unwrap()).collect();
    assert!(modes.contains(&"contact"), "reaches Contact: {modes:?}");
    assert_eq!(s["mode"], "safe-stop");
    assert_eq!(s["device_enabled"], false);
    let torques: Vec<f64> = s["final_torques_nm"].as_array().unwrap().iter().map(|t| t.as_f64().unwrap()).collect();
    assert_eq!(torques, vec![0.0; 6], "the last torque command is zero");
    // The binary's last second in contact against the co-simulation's steady push (its last 0.2 s): the same
    // penetration within BINARY_PENETRATION_TOLERANCE_M, the force the controller renders within 10 % of the hand's.
    let w = &s["contact_window"];
    let pen = w["penetration_m"].as_f64().expect("a second with contact");
    let force = w["force_n"].as_f64().unwrap();
    let setup = Setup::load(&crate::repo_config()).expect("setup");
    let run = tau_cosim::run(&setup, &Scenario::load(&scenario).unwrap(), None).expect("cosim runs");
    let tail: Vec<_> = run.samples.iter().filter(|x| x.t_s >= run.samples.last().unwrap().t_s - 0.2).collect();
    let cosim_pen = tail.iter().map(|x| x.penetration_m.unwrap()).sum::<f64>() / tail.len() as f64;
    let cosim_force = tail.iter().map(|x| x.force_normal_n.unwrap()).sum::<f64>() / tail.len() as f64;
    eprintln!("binary: penetration {pen:e} m, force {force} N; co-simulation: {cosim_pen:e} m, {cosim_force} N");
    assert!(
        (pen - cosim_pen).abs() <= BINARY_PENETRATION_TOLERANCE_M,
        "penetration {pen} vs co-simulation {cosim_pen}: {w}"
    );
    assert!((force - cosim_force).abs() <= 0.1 * cosim_force, "force {force} N vs co-simulation {cosim_force} N");
}
