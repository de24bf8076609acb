//! A gain file under a matching hash is still checked on load (`Setup::new`): every runtime entry finite and
//! within `tau_config::gains::GAIN_ENTRY_MAX`, and the closed loop of the loaded `L`, `l_i`, `l_u` on the model's
//! own linearization stable with margin (`tau_design::spectral_radius_max`). Each case is the committed
//! `config/gains.json` with one edit, beside a copy of `config/tau.toml` that points to it, refused with its
//! message.
//!
//! Not here: the format checks of the gain file (shape, version, hash: `tau-config`), the radius computation
//! itself (`tau-control`'s `the_spectral_radius_of_given_gains_is_the_designs_and_that_of_the_loop_they_close`).

use std::path::{Path, PathBuf};

use serde_json::Value;
use tau_setup::Setup;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// `config/tau.toml` in `dir` with its gain file `gains.json` there, the committed one edited by `edit`.
fn fixture(dir: &Path, edit: impl FnOnce(&mut Value)) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let mut gains: Value =
        serde_json::from_str(&std::fs::read_to_string(repo().join("config/gains.json")).unwrap()).unwrap();
    edit(&mut gains);
    std::fs::write(dir.join("gains.json"), serde_json::to_string_pretty(&gains).unwrap()).unwrap();
    let scenarios = repo().join("config/scenarios");
    let text = std::fs::read_to_string(repo().join("config/tau.toml")).unwrap().replacen(
        "scenario = \"scenarios/",
        &format!("scenario = \"{}/", scenarios.display()),
        1,
    );
    let path = dir.join("tau.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn scale(gains: &mut Value, key: &str, columns: std::ops::Range<usize>, by: f64) {
    for row in gains[key].as_array_mut().unwrap() {
        for (j, x) in row.as_array_mut().unwrap().iter_mut().enumerate() {
            if columns.contains(&j) {
                *x = Value::from(x.as_f64().unwrap() * by);
            }
        }
    }
}

#[test]
fn gains_beyond_their_bound_or_without_a_stable_margin_are_refused_on_load() {
    let root = std::env::temp_dir().join(format!("tau-setup-gains-{}", std::process::id()));
    type Edit = Box<dyn FnOnce(&mut Value)>;
    let cases: Vec<(&str, Edit, String)> = vec![
        (
            "huge-entry",
            Box::new(|g| g["L"][2][5] = Value::from(1e308)),
            "`L`: row 3, column 6 is 1e308, beyond ±1e9 (GAIN_ENTRY_MAX: a gain that large turns one encoder \
             count into thousands of N·m); the file was edited or broken, regenerate it with `tau design --config"
                .into(),
        ),
        (
            "huge-observer-entry",
            Box::new(|g| g["observer_k"][17][0] = Value::from(-2e9)),
            "`observer_k`: row 18, column 1 is -2e9, beyond ±1e9".into(),
        ),
        (
            // Positive feedback on the angles: the loop diverges (the file still claims 0.99).
            "angle-sign-flipped",
            Box::new(|g| scale(g, "L", 6..12, -1.0)),
            "`L`, `l_i`, `l_u`: the loop these gains close on the model's linearization at the operating point has \
             spectral radius 1.2"
                .into(),
        ),
        (
            // A hundredth of the integral action: stable on paper, but its slowest mode takes 10 s to decay.
            "integral-weak",
            Box::new(|g| scale(g, "l_i", 0..6, 0.01)),
            "has spectral radius 0.99990".into(),
        ),
    ];
    for (name, edit, expect) in cases {
        let path = fixture(&root.join(name), edit);
        let err = Setup::load(&path).expect_err(&format!("{name} must be refused")).to_string();
        let gains = root.join(name).join("gains.json");
        assert!(err.contains(&format!("{}", gains.display())), "{name}: names the gain file: {err}");
        assert!(err.contains(&expect), "{name}:\n  expected: {expect}\n  got:      {err}");
        if let Some((key, _)) = expect.strip_prefix('`').and_then(|e| e.split_once("`: row")) {
            // Positioned at the key's line in the file.
            let text = std::fs::read_to_string(&gains).unwrap();
            let line = text.lines().position(|l| l.trim_start().starts_with(&format!("\"{key}\":"))).unwrap() + 1;
            assert!(err.contains(&format!("gains.json:{line}:")), "{name}: at line {line}: {err}");
        }
        if name.starts_with("angle") || name.starts_with("integral") {
            assert!(
                err.contains(
                    ", above 0.999000499833375 (1 − margin: every mode must decay by e within 1 s; the file \
                     claims 0.99004985873734"
                ),
                "{name}: {err}"
            );
        }
    }
    // The committed gains, through the same path, load.
    let path = fixture(&root.join("committed"), |_| {});
    Setup::load(&path).expect("the committed gains load");
    let _ = std::fs::remove_dir_all(&root);
}
