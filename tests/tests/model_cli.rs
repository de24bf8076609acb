//! `tau linearize`, `tau design`, `tau equilibrium`, `tau validate-linear` as a user runs them, and the committed
//! artefacts they produce (`config/gains.json`, `docs/figures/validate-linear.svg`) checked current.
//!
//! Not here: the numerics of the model and the design (tested in their crates).

use tau_tests::{json_stdout, run, workspace_root};

fn temp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("tau-model-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn design_is_stable_with_a_tiny_riccati_residual_and_the_committed_gains_are_current() {
    let dir = temp("design");
    let out = dir.join("gains.json");
    let res = run("tau", &["design", "--out", out.to_str().unwrap(), "--json"]);
    assert!(res.status.success(), "{}", String::from_utf8_lossy(&res.stderr));
    let v = json_stdout(&res);
    let rho = v["spectral_radius"].as_f64().unwrap();
    let residual = v["riccati_residual_rel"].as_f64().unwrap();
    assert!(rho < 1.0, "closed loop unstable: {rho}");
    assert!(residual < 1e-9, "Riccati residual {residual}");
    let g: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    for (key, rows, cols) in
        // config/tau.toml designs for one period of transport delay: Q and P are over [q̇, q, u_prev, i].
        [
            ("L", 6, 12),
            ("l_i", 6, 6),
            ("l_u", 6, 6),
            ("Q", 24, 24),
            ("R", 6, 6),
            ("Phi", 12, 12),
            ("Gamma", 12, 6),
            ("P", 24, 24),
            ("observer_phi", 18, 18),
            ("observer_gamma", 18, 6),
            ("observer_k", 18, 6),
        ]
    {
        let m = g[key].as_array().unwrap_or_else(|| panic!("{key} missing"));
        assert_eq!(m.len(), rows, "{key}");
        assert!(m.iter().all(|r| r.as_array().unwrap().len() == cols), "{key}");
    }
    assert_eq!(g["u_eq_nm"].as_array().unwrap().len(), 6);
    assert_eq!(g["period_s"].as_f64(), Some(0.001));
    let committed = std::fs::read_to_string(workspace_root().join("config/gains.json")).unwrap();
    assert!(
        committed == std::fs::read_to_string(&out).unwrap(),
        "config/gains.json is stale: run `tau design --out config/gains.json`"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn linearize_writes_every_matrix_as_plain_csv() {
    let dir = temp("lin");
    let res = run("tau", &["linearize", "--out", dir.to_str().unwrap(), "--json"]);
    assert!(res.status.success(), "{}", String::from_utf8_lossy(&res.stderr));
    let v = json_stdout(&res);
    for (name, rows, cols) in [
        ("A", 12, 12),
        ("B", 12, 6),
        ("C", 12, 12),
        ("D", 12, 6),
        ("A_tilde", 12, 12),
        ("B_tilde", 12, 6),
        ("Phi", 12, 12),
        ("Gamma", 12, 6),
    ] {
        let text = std::fs::read_to_string(dir.join(format!("{name}.csv"))).unwrap();
        let parsed: Vec<Vec<f64>> = text
            .lines()
            .map(|l| l.split(',').map(|x| x.parse::<f64>().unwrap_or_else(|_| panic!("{name}: {x}"))).collect())
            .collect();
        assert_eq!(parsed.len(), rows, "{name}");
        assert!(parsed.iter().all(|r| r.len() == cols), "{name}");
    }
    // x̃ = [q̇, q]: the lower half of Ã is [I, 0] (q̇ is the derivative of q).
    let a: Vec<Vec<f64>> = std::fs::read_to_string(dir.join("A_tilde.csv"))
        .unwrap()
        .lines()
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    for (i, row) in a[6..].iter().enumerate() {
        for (j, x) in row.iter().enumerate() {
            let expect = if j == i { 1.0 } else { 0.0 };
            assert!((x - expect).abs() < 1e-6, "A_tilde[{}][{j}] = {x}", 6 + i);
        }
    }
    let agreement = v["step_agreement"]["A_tilde"].as_f64().unwrap();
    assert!(agreement < 1e-6, "step sizes disagree: {agreement}");
    let model: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("model.json")).unwrap()).unwrap();
    assert_eq!(model["period_s"].as_f64(), Some(0.001));
    assert_eq!(model["joint_state_order"].as_array().unwrap().len(), 12);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn equilibrium_reports_table4_beside_ours() {
    let res = run("tau", &["equilibrium", "--json"]);
    assert!(res.status.success(), "{}", String::from_utf8_lossy(&res.stderr));
    let v = json_stdout(&res);
    let t4: Vec<f64> = v["table4_nmm"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert_eq!(t4, vec![329.2573, -196.7850, -329.2573, -0.4797, 0.0, 849.9554]);
    let ours: Vec<f64> = v["torques_nmm"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    // Mirror symmetry of G0: joints 1 and 3 opposite, 2 and 4 equal, 5 zero.
    assert!((ours[0] + ours[2]).abs() < 1e-9 && (ours[1] - ours[3]).abs() < 1e-9 && ours[4].abs() < 1e-9, "{ours:?}");
    let text = run("tau", &["equilibrium"]);
    assert!(String::from_utf8_lossy(&text.stdout).contains("Table 4"));
}

#[test]
fn validate_linear_error_grows_with_the_pulse_and_the_committed_plot_is_current() {
    let dir = temp("val");
    let svg = dir.join("v.svg");
    let res = run("tau", &["validate-linear", "--out", svg.to_str().unwrap(), "--json"]);
    assert!(res.status.success(), "{}", String::from_utf8_lossy(&res.stderr));
    let v = json_stdout(&res);
    let p = v["pulses"].as_array().unwrap();
    let small = p[0]["relative_error"].as_f64().unwrap();
    let large = p[1]["relative_error"].as_f64().unwrap();
    assert!(small < 0.01, "the linear model holds for a small pulse: {small}");
    assert!(large > small, "the error grows with the pulse: {small} vs {large}");
    let fresh = std::fs::read_to_string(&svg).unwrap();
    let committed = std::fs::read_to_string(workspace_root().join("docs/figures/validate-linear.svg")).unwrap();
    assert!(
        fresh == committed,
        "docs/figures/validate-linear.svg is stale: `tau validate-linear --out docs/figures/validate-linear.svg`"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_gain_file_for_another_configuration_is_refused() {
    // tau-config's loader: the committed gains belong to config/tau.toml; a changed mass model changes the hash.
    let root = workspace_root();
    let text = std::fs::read_to_string(root.join("config/tau.toml")).unwrap().replacen(
        "mass_kg = 0.2\n",
        "mass_kg = 0.3\n",
        1,
    );
    let dir = temp("hash");
    std::fs::write(dir.join("tau.toml"), text).unwrap();
    std::fs::copy(root.join("config/gains.json"), dir.join("gains.json")).unwrap();
    let changed = tau_config::Config::load(&dir.join("tau.toml")).unwrap();
    let err = tau_config::GainFile::load(&changed.gain_file(), &changed).unwrap_err();
    assert!(err.to_string().contains("model_hash") && err.to_string().contains("tau design"), "{err}");
    let original = tau_config::Config::load(&root.join("config/tau.toml")).unwrap();
    tau_config::GainFile::load(&original.gain_file(), &original)
        .expect("the committed gains match the committed config");
    std::fs::remove_dir_all(&dir).ok();
}
