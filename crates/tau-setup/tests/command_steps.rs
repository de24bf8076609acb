//! Commands cannot make a step (issue 13, item 4): a wall moved 20 mm through the tool, a wall added through the
//! tool, a wall removed while it holds the tool, the stiffness scale stepped 0.1 → 1.0 and the output switched
//! on again in contact change no joint torque per cycle by more than the soft-start rate (`torque_nm_max /
//! soft_start_s`, or the documented 1 s when `soft_start_s = 0`) times the period, beyond what the controller
//! itself does in the same window without the command; and the loop does not fault.
//!
//! Each case runs the daemon's loop in-process as the daemon builds it (`tau_setup::build` of the shipped
//! `config/tau.toml`, the simulated device, `tau_loop::LoopCore` on a manual clock), once without the command
//! (the baseline) and once with it, and compares every cycle of the window after the command.
//!
//! Not here: the slew's own arithmetic (`tau-setup`'s `cycle.rs` unit tests), validation of the commands
//! (`tau-ipc`).

use std::path::PathBuf;

use tau_device::JOINTS;
use tau_loop::{Commands, CycleInput, LoopCore, ManualClock, Mode};
use tau_setup::{CommandRamp, CycleCommand, DaemonConfig, DevicePlan};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The shipped configuration (its `[safety] soft_start_s` included) with `auto_arm`, the scenario `scenario` (or
/// none) and `walls` (`[[wall]]` tables) for the simulated device, IPC off.
fn config(name: &str, scenario: Option<&str>, walls: &str) -> DaemonConfig {
    let config = repo().join("config");
    let text = std::fs::read_to_string(config.join("tau.toml")).unwrap();
    let text = text
        .replacen("gain_file = \"gains.json\"", &format!("gain_file = {:?}", config.join("gains.json")), 1)
        .replacen("auto_arm = false", "auto_arm = true", 1)
        // Armed by itself after one still cycle (not 200), so the scenario's times are the cycles' (the hand acts
        // from the arming on).
        .replacen("\nstill_cycles = 200 ", "\nstill_cycles = 1   ", 1)
        .replacen("required = true", "required = false", 1)
        .replacen("[ipc]\nenabled = true", "[ipc]\nenabled = false", 1);
    let scenario_line = "scenario = \"scenarios/wall-push-10n.toml\"";
    assert!(text.contains(scenario_line), "config/tau.toml names its scenario");
    let text = match scenario {
        Some(s) => text.replacen(scenario_line, &format!("scenario = {:?}", config.join("scenarios").join(s)), 1),
        None => text.replacen(scenario_line, "", 1),
    };
    // Exact encoders: with quantization the contact gains turn every count into ≈ 0.25 N·m of chatter
    // (docs/rendering.md), which would hide a step of that size; the plant's other realism stays on.
    let text = text.replacen("# quantization = true", "quantization = false", 1) + walls;
    let dir = std::env::temp_dir().join(format!("tau-setup-steps-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("tau.toml");
    std::fs::write(&path, text).unwrap();
    DaemonConfig::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// Torques of every cycle (N·m) and the first fault, running `cycles` cycles with `commands` applied at the
/// boundary before their cycle.
fn run(cfg: &DaemonConfig, commands: &[(usize, CycleCommand)], cycles: usize) -> (Vec<[f64; JOINTS]>, Option<Mode>) {
    let r = run_with(cfg, commands, &[], cycles, None);
    (r.torques, r.fault)
}

/// What a run gives.
struct Run {
    /// Every cycle's torques (N·m).
    torques: Vec<[f64; JOINTS]>,
    /// The first fault, and its cycle.
    fault: Option<Mode>,
    fault_cycle: Option<usize>,
    /// Every cycle's (contact, penetration (m)).
    contact: Vec<(bool, f64)>,
    /// Walls commanded and walls rendered at the end.
    walls_at_end: (usize, usize),
}

/// [`run`] with the loop's own commands (`loop_commands`, taken in their cycle) and another command ramp.
fn run_with(
    cfg: &DaemonConfig,
    commands: &[(usize, CycleCommand)],
    loop_commands: &[(usize, Commands)],
    cycles: usize,
    ramp: Option<CommandRamp>,
) -> Run {
    let rig = tau_setup::build(cfg).unwrap_or_else(|e| panic!("{e}"));
    let DevicePlan::Sim(plan) = rig.device else { panic!("a simulated device") };
    let (mut dev, mut cycle) = (plan.device, rig.cycle);
    if let Some(r) = ramp {
        cycle = cycle.with_ramp(r);
    }
    let mut contact = Vec::with_capacity(cycles);
    let mut core = LoopCore::new(cfg.loop_settings());
    let clock = ManualClock::new(0);
    let mut torques = Vec::with_capacity(cycles);
    let (mut fault, mut fault_cycle) = (None, None);
    for k in 0..cycles {
        for (_, c) in commands.iter().filter(|(at, _)| *at == k) {
            assert!(cycle.apply(*c), "cycle {k}: {c:?} is applied");
            if let CycleCommand::MoveWall { point_m, normal, .. } | CycleCommand::AddWall { point_m, normal } = *c {
                // The case is what it says: the commanded wall goes through the tool, by 1 mm at least.
                let wall = tau_haptics::Wall::new(point_m.into(), normal.into()).unwrap();
                let depth_m = wall.penetration_m(&core.record().tcp_position_m.into());
                assert!(depth_m >= 1e-3, "cycle {k}: {c:?}: the tool is {depth_m} m inside it, not through");
            }
        }
        let commands = loop_commands.iter().find(|(at, _)| *at == k).map(|(_, c)| *c).unwrap_or_default();
        let input = CycleInput { deadline_ns: k as u64 * cfg.period_ns, commands, ..Default::default() };
        let rec = core.cycle(&mut dev, &mut cycle, &clock, &input);
        torques.push(rec.torque_nm);
        contact.push((rec.contact, rec.penetration_m));
        clock.advance_ns(cfg.period_ns);
        if fault.is_none() && matches!(core.mode(), Mode::Fault(_)) {
            (fault, fault_cycle) = (Some(core.mode()), Some(k));
        }
    }
    if !commands.is_empty() || !loop_commands.is_empty() {
        let behind_mm: Vec<f64> = cycle
            .walls()
            .iter()
            .zip(cycle.rendered_walls())
            .map(|(c, r)| (c.signed_distance_m(&r.point_m()) * -1e6).round() / 1e3)
            .collect();
        eprintln!(
            "after {cycles} cycles the rendered walls lie {behind_mm:?} mm behind the commanded ones; {} rendered, \
             {} commanded",
            cycle.rendered_walls().len(),
            cycle.walls().len()
        );
    }
    Run { torques, fault, fault_cycle, contact, walls_at_end: (cycle.walls().len(), cycle.rendered_walls().len()) }
}

/// Largest and root-mean-square per-cycle torque change per joint over `window` (N·m).
fn steps(torques: &[[f64; JOINTS]], window: std::ops::Range<usize>) -> ([f64; JOINTS], [f64; JOINTS]) {
    let (mut worst, mut sum_sq) = ([0.0_f64; JOINTS], [0.0_f64; JOINTS]);
    let n = window.len() as f64;
    for k in window {
        for j in 0..JOINTS {
            let d = (torques[k][j] - torques[k - 1][j]).abs();
            worst[j] = worst[j].max(d);
            sum_sq[j] += d * d;
        }
    }
    (worst, sum_sq.map(|s| (s / n).sqrt()))
}

/// How much more a run with the command may change the torque per cycle than the baseline, as a factor of the
/// baseline's own change: the two runs part at the encoder-count level after the command (quantization noise
/// of ≈ 0.25 N·m per count at the contact gains, docs/rendering.md), so their largest and rms changes differ by
/// a few per cent without any step; a step shows as the limits (1.5 / 2.0 N·m) or a fault.
const NOISE_FACTOR: f64 = 1.0;

/// The soft-start rate per cycle (N·m), computed here from the configuration alone: `torque_nm_max /
/// soft_start_s × period`, with `soft_start_s = 0` read as 1 s (docs/rendering.md, "Commands at run time").
fn rate_per_cycle_nm(cfg: &DaemonConfig) -> [f64; JOINTS] {
    let soft = cfg.tau.daemon.safety.soft_start_s;
    let ramp_s = if soft > 0.0 { soft } else { 1.0 };
    cfg.tau.torque_nm_max.map(|t| t / ramp_s * cfg.period_ns as f64 * 1e-9)
}

/// Runs `cfg` with and without `commands` (the first one at `at`) and checks the window `at .. cycles`.
fn check(name: &str, cfg: &DaemonConfig, baseline: &[(usize, CycleCommand)], commands: &[(usize, CycleCommand)]) {
    let at = commands.iter().map(|(k, _)| *k).min().unwrap();
    let mut with = baseline.to_vec();
    with.extend_from_slice(commands);
    check_run(name, cfg, baseline, &with, &[], at);
}

const CYCLES: usize = 1_500;

/// Runs `cfg` with the cycle commands `baseline`, and with `commands` and `loop_commands`, and checks the window
/// `at .. CYCLES`; returns the run with the commands.
fn check_run(
    name: &str,
    cfg: &DaemonConfig,
    baseline: &[(usize, CycleCommand)],
    commands: &[(usize, CycleCommand)],
    loop_commands: &[(usize, Commands)],
    at: usize,
) -> Run {
    let (base, base_fault) = run(cfg, baseline, CYCLES);
    assert_eq!(base_fault, None, "{name}: the baseline runs without a fault");
    let with = run_with(cfg, commands, loop_commands, CYCLES, None);
    let (torques, fault) = (&with.torques, with.fault);
    let window = at..CYCLES;
    let ((b_max, b_rms), (c_max, c_rms)) = (steps(&base, window.clone()), steps(torques, window));
    let rate = rate_per_cycle_nm(cfg);
    let mn = |v: [f64; JOINTS]| v.map(|x| (x * 1e6).round() / 1e3); // mN·m, 3 decimals
    eprintln!(
        "{name}: per-cycle |Δτ| (mN·m), joints 1..6: largest {:?} (baseline {:?}); rms {:?} (baseline {:?}); \
         soft-start rate × period {:?}",
        mn(c_max),
        mn(b_max),
        mn(c_rms),
        mn(b_rms),
        mn(rate)
    );
    assert_eq!(fault, None, "{name}: the loop faulted after the command");
    for j in 0..JOINTS {
        for (what, c, b) in [("largest", c_max[j], b_max[j]), ("rms", c_rms[j], b_rms[j])] {
            assert!(
                c <= NOISE_FACTOR * b + rate[j],
                "{name}: joint {}: {what} |Δτ| per cycle {:.6} N·m, above {NOISE_FACTOR} × the baseline's {:.6} + \
                 the soft-start rate's {:.6}",
                j + 1,
                c,
                b,
                rate[j]
            );
        }
    }
    with
}

/// The home point (m) plus `offset_m`.
fn at_home(cfg: &DaemonConfig, offset_m: [f64; 3]) -> [f64; 3] {
    let home = cfg.tau.kinematics.geometry().home.position_m;
    [home.x + offset_m[0], home.y + offset_m[1], home.z + offset_m[2]]
}

const X: [f64; 3] = [1.0, 0.0, 0.0];

/// The wall-push scenario: the hand holds the tool on the wall 10 mm in front of the centre from ≈ 0.27 s and
/// pushes with 10 N from 0.6 s; the command comes at 0.9 s.
#[test]
fn a_wall_moved_or_added_through_the_tool_in_contact_does_not_step_the_torque() {
    let cfg = config("contact", Some("wall-push-10n.toml"), "");
    let through = CycleCommand::MoveWall { index: 0, point_m: at_home(&cfg, [0.01, 0.0, 0.0]), normal: X };
    check("contact, wall 0 moved 20 mm through the tool", &cfg, &[], &[(900, through)]);
    // The tool has slid ≈ 7.4 mm up the wall by then: the floor is ≈ 5 mm above it.
    let floor = CycleCommand::AddWall { point_m: at_home(&cfg, [0.0, 0.0, 0.0125]), normal: [0.0, 0.0, 1.0] };
    check("contact, a floor added ≈ 5 mm above the tool", &cfg, &[], &[(900, floor)]);
}

/// The free-space scenario: the hand (a 200 N/m spring) carries the tool 10 mm along +x by 0.4 s, then along
/// y; a wall 10 mm behind the start (`[[wall]]`) is moved at 0.5 s to 5 mm past the tool (25 mm); another wall is
/// added 10 mm past it.
#[test]
fn a_wall_moved_or_added_through_the_free_tool_does_not_step_the_torque() {
    let wall = "\n[[wall]]\npoint_offset_m = [-0.01, 0.0, 0.0]\nnormal = [1.0, 0.0, 0.0]\n";
    let cfg = config("free", Some("free-space.toml"), wall);
    let through = CycleCommand::MoveWall { index: 0, point_m: at_home(&cfg, [0.015, 0.0, 0.0]), normal: X };
    check("free, wall 0 moved 25 mm, 5 mm through the tool", &cfg, &[], &[(500, through)]);
    let added = CycleCommand::AddWall { point_m: at_home(&cfg, [0.02, 0.0, 0.0]), normal: X };
    check("free, a wall added 10 mm past the tool", &cfg, &[], &[(500, added)]);
}

/// The wall-push scenario at stiffness scale 0.1 (set in free space, before the contact), stepped to 1.0 while
/// the hand pushes with 10 N.
#[test]
fn a_stiffness_step_in_contact_does_not_step_the_torque() {
    let cfg = config("stiffness", Some("wall-push-10n.toml"), "");
    let soft = [(1, CycleCommand::SetStiffnessScale(0.1))];
    check("contact, stiffness scale 0.1 → 1.0", &cfg, &soft, &[(900, CycleCommand::SetStiffnessScale(1.0))]);
}

/// The wall-push scenario: wall 0, holding the tool under the 10 N push, removed at 0.9 s. It leaves the
/// commanded walls at once and retreats, still rendered, at the bounded speed: the hand keeps the tool on it.
#[test]
fn a_wall_removed_while_it_holds_the_tool_does_not_step_the_torque() {
    let cfg = config("remove", Some("wall-push-10n.toml"), "");
    let remove = [(900, CycleCommand::RemoveWall { index: 0 })];
    let run = check_run("contact, wall 0 removed under a 10 N push", &cfg, &[], &remove, &[], 900);
    assert_eq!(run.walls_at_end, (0, 1), "removed from the commanded walls, still retreating from the pushed tool");
    assert!(run.contact[CYCLES - 1].0, "the pushed tool is still held by the retreating wall");
}

/// The release scenario: wall 0 removed at 0.7 s under the 10 N push (0.5–0.8 s); the hand pulls away from
/// 0.8 s: the retreating wall lets the tool go as any wall does (no pull into it), then it is dropped.
#[test]
fn a_removed_wall_is_dropped_once_the_tool_is_free_of_it() {
    let cfg = config("remove-release", Some("release.toml"), "");
    let remove = [(700, CycleCommand::RemoveWall { index: 0 })];
    let run = check_run("contact, wall 0 removed, then the hand pulls away", &cfg, &[], &remove, &[], 700);
    assert_eq!(run.walls_at_end, (0, 0), "the tool free of it, the removed wall is no longer rendered");
    let released = (700..CYCLES).find(|&k| !run.contact[k].0).expect("the tool is let go");
    assert!((800..830).contains(&released), "held until the hand pulls (0.8 s), let go at cycle {released}");
}

/// The wall-push scenario: the output switched off at 0.9 s (torque zero at once: a stop) and on again two
/// cycles later, in contact under the 10 N push. With `soft_start_s = 0` the re-arm by command still ramps
/// the limits over 1 s (`LoopSettings::rearm_soft_start_ns_min`): no step from zero to the holding torque.
/// The price, on the simulated device: nothing holds the tool while the limits are low (0.83 N·m holds it
/// against gravity and the push), the hand and gravity carry it out of the workspace and the loop stops it (a
/// fault, torque zero: a stop is not a step the rule bounds); the window checked ends there.
#[test]
fn output_on_again_in_contact_does_not_step_the_torque() {
    const OFF: usize = 900;
    const ON: usize = 902;
    let cfg = config("rearm", Some("wall-push-10n.toml"), "");
    let off = Commands { disarm: true, ..Commands::default() };
    let on = Commands { arm: true, ..Commands::default() };
    let (base, _) = run(&cfg, &[], CYCLES);
    let run = run_with(&cfg, &[], &[(OFF, off), (ON, on)], CYCLES, None);
    assert_eq!(run.torques[ON - 1], [0.0; JOINTS], "output off: zero torque");
    assert!(run.contact[OFF - 1].0, "in contact when switched off");
    let end = run.fault_cycle.unwrap_or(CYCLES);
    assert!(end > ON + 20, "armed for a while before any fault, faulted at cycle {end}");
    let ((c_max, _), (b_max, _)) = (steps(&run.torques, ON..end), steps(&base, ON..end));
    let rate = rate_per_cycle_nm(&cfg);
    let mn = |v: [f64; JOINTS]| v.map(|x| (x * 1e6).round() / 1e3);
    let held_mn = mn(base[OFF - 1]);
    eprintln!(
        "contact, output off at cycle {OFF}, on at {ON}: per-cycle |Δτ| (mN·m) from {ON} to {end}: largest {:?} \
         (baseline {:?}); soft-start rate × period {:?}; holding torque before {held_mn:?}; then {:?} at cycle \
         {end}",
        mn(c_max),
        mn(b_max),
        mn(rate),
        run.fault
    );
    // The torque never leaves the limits ramped over 1 s from the arming cycle: it starts from zero and its
    // envelope grows by the soft-start rate per cycle. Within it, the law's clamped request may change sign from
    // one cycle to the next (up to twice the envelope: measured 3 × the rate per cycle in the first cycles).
    for k in ON..end {
        for (j, (tau_nm, rate_nm)) in run.torques[k].iter().zip(rate).enumerate() {
            let envelope_nm = rate_nm * (k - ON) as f64;
            assert!(
                tau_nm.abs() <= envelope_nm + 1e-12,
                "cycle {k}: joint {}: {tau_nm:.6} N·m after re-arming, above the soft start's {envelope_nm:.6}",
                j + 1
            );
        }
    }
}

/// A free wall the tool would be inside starts 2 × escape distance (4 mm) behind the tool and approaches it; on
/// reaching it, it holds the tool where it is: contact begins at the surface (no entry step), not 0.1 mm inside
/// it. Here with a ramp fast enough (1 mm per cycle) to reach the tool within the run.
#[test]
fn a_free_wall_reaching_the_tool_holds_it_at_the_surface() {
    let wall = "\n[[wall]]\npoint_offset_m = [-0.01, 0.0, 0.0]\nnormal = [1.0, 0.0, 0.0]\n";
    let cfg = config("reach", Some("free-space.toml"), wall);
    let fast = CommandRamp { rate_nm_per_s: [1e9; JOINTS], ramp_s: 1e-9, period_s: 1e-3 };
    let through = CycleCommand::MoveWall { index: 0, point_m: at_home(&cfg, [0.015, 0.0, 0.0]), normal: X };
    let contact = run_with(&cfg, &[(500, through)], &[], 520, Some(fast)).contact;
    let first = (500..520).find(|&k| contact[k].0).expect("the wall reaches the tool within 20 cycles");
    assert!(first > 501, "the wall starts out of reach, contact at cycle {first}");
    let penetration_m = contact[first].1;
    // At the surface as the last cycle's pose saw it: within one cycle of the tool's own motion (the hand moves
    // it at ≈ 12 mm/s here), far from the 0.1 mm an ordinary entry takes.
    assert!(penetration_m.abs() < 2.5e-5, "contact begins at the surface, {penetration_m} m inside it");
}

/// The bounds as numbers, at the operating point of the shipped configuration (docs/rendering.md quotes them):
/// the soft-start rate, the slew's share of it per cycle, and the speed of a wall pushing the tool along ±x, ±y,
/// ±z.
#[test]
fn the_bounds_come_from_the_configuration() {
    let cfg = config("bounds", None, "");
    let rig = tau_setup::build(&cfg).unwrap();
    let DevicePlan::Sim(plan) = rig.device else { panic!("a simulated device") };
    let (mut dev, mut cycle) = (plan.device, rig.cycle);
    let ramp = *cycle.ramp();
    assert_eq!(cfg.tau.daemon.safety.soft_start_s, 0.0, "config/tau.toml soft-starts at once");
    assert_eq!(ramp.ramp_s, CommandRamp::DEFAULT_RAMP_S, "soft_start_s = 0 reads as the default ramp");
    assert_eq!(ramp.rate_nm_per_s, cfg.tau.torque_nm_max.map(|t| t / CommandRamp::DEFAULT_RAMP_S));
    let mut core = LoopCore::new(cfg.loop_settings());
    let clock = ManualClock::new(0);
    for k in 0..3 {
        core.cycle(&mut dev, &mut cycle, &clock, &CycleInput { deadline_ns: k * cfg.period_ns, ..Default::default() });
    }
    let h = ramp.period_s;
    let speeds_mm_per_s: Vec<f64> = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
        .iter()
        .flat_map(|n| [1.0, -1.0].map(|sign| nalgebra::Vector3::from(*n) * sign))
        .map(|n| (cycle.wall_step_m(&n, 1) / h * 1e6).round() / 1e3)
        .collect();
    eprintln!(
        "rate {:?} N·m/s over {} s; direct share per cycle {:?} N·m; wall speed along +x −x +y −y +z −z {:?} mm/s",
        ramp.rate_nm_per_s,
        ramp.ramp_s,
        ramp.budget_nm(1),
        speeds_mm_per_s
    );
    for v in &speeds_mm_per_s {
        assert!((0.01..=10.0).contains(v), "wall speed {v} mm/s");
    }
}
