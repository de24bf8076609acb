//! The gain schedule through its whole path: `control.schedule_points_per_axis` in a copy of `config/tau.toml`,
//! the designs at the grid's nodes written into the gain file as `tau design` writes them, loaded by
//! `Setup::load` with every node's closed loop recomputed on the model's own linearization there, and checked
//! between the nodes: at every cell centre the blended gains (the runtime blend the cycle uses) stabilise the
//! linearised loop there with the required margin and are closer to a design made there than the single design
//! is. An edited node or grid is refused with the node or key named.
//!
//! Not here: the blend's arithmetic (`tau-law`'s unit tests), its allocation-freedom (`tau-cycle`'s `no_alloc`).

use std::path::{Path, PathBuf};

use serde_json::Value;
use tau_config::Config;
use tau_setup::Setup;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A copy of `config/tau.toml` in `dir` with `schedule_points_per_axis = points`, and (for `points ≥ 2`) its gain
/// file designed and then edited by `edit`.
fn fixture(dir: &Path, points: u32, edit: impl FnOnce(&mut Value)) -> PathBuf {
    std::fs::create_dir_all(dir).unwrap();
    let scenarios = repo().join("config/scenarios");
    let text = std::fs::read_to_string(repo().join("config/tau.toml"))
        .unwrap()
        .replacen("scenario = \"scenarios/", &format!("scenario = \"{}/", scenarios.display()), 1)
        .replacen("schedule_points_per_axis = 0", &format!("schedule_points_per_axis = {points}"), 1);
    assert!(text.contains(&format!("schedule_points_per_axis = {points} ")), "config/tau.toml has the key");
    let path = dir.join("tau.toml");
    std::fs::write(&path, text).unwrap();
    if let Ok(config) = Config::load(&path) {
        let design = tau_design::design(&config).unwrap();
        let model = tau_design::model(&config).unwrap();
        let nodes = tau_design::design_schedule(&config, &model, &design.weights, points as usize, 2).unwrap();
        let mut gains = serde_json::to_value(design.scheduled_gain_file(&config, &nodes).unwrap()).unwrap();
        edit(&mut gains);
        std::fs::write(dir.join("gains.json"), serde_json::to_string_pretty(&gains).unwrap()).unwrap();
    }
    path
}

#[test]
fn a_scheduled_gain_file_loads_and_its_blend_is_stable_and_closer_to_local_designs_between_the_nodes() {
    let root = std::env::temp_dir().join(format!("tau-setup-schedule-{}", std::process::id()));
    let path = fixture(&root.join("three"), 3, |_| {});
    let setup = Setup::load(&path).expect("the scheduled gains load");
    let schedule = setup.gains.schedule.clone().expect("a schedule");
    assert_eq!(schedule.nodes().len(), 27);
    let w = &setup.config.kinematics.geometry().workspace;
    let expected = [w.center_m.x - 0.025, w.center_m.x, w.center_m.x + 0.025];
    assert!(schedule.axes_m()[0].iter().zip(expected).all(|(a, b)| (a - b).abs() < 1e-15), "{:?}", schedule.axes_m());
    // The operating point is the grid's centre node: its design is the file's top-level one.
    let centre = &schedule.nodes()[13];
    assert_eq!(centre.l, nalgebra::SMatrix::<f64, 6, 12>::from_fn(|r, c| setup.gains.law.l[r][c]));
    let cells = tau_setup::schedule::check_cells(&setup.config, &setup.model, &schedule, &setup.gains, 2).unwrap();
    assert_eq!(cells.len(), 8);
    for c in &cells {
        assert!(c.spectral_radius < c.spectral_radius_max, "{c:?}");
        assert!(c.blend_error_rel < 0.01, "the blend is within 1 % of a design at the cell centre: {c:?}");
        assert!(c.blend_error_rel < c.one_point_error_rel / 3.0, "closer than the single design: {c:?}");
    }
    // A redesign for another period keeps the schedule: the same grid, every node redesigned for 0.5 ms.
    let faster = setup.gains_for(5e-4, &tau_setup::WeightOverrides::default()).expect("redesign");
    assert_eq!(faster.law.period_s, 5e-4);
    let redesigned = faster.schedule.expect("still scheduled");
    // (The file's axes went through JSON: serde_json's default float parsing may differ from them by an ulp.)
    for (a, b) in redesigned.axes_m().iter().flatten().zip(schedule.axes_m().iter().flatten()) {
        assert!((a - b).abs() < 1e-15, "{:?} vs {:?}", redesigned.axes_m(), schedule.axes_m());
    }
    assert!(redesigned.nodes()[13].l != schedule.nodes()[13].l, "the nodes are redesigned for the new period");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn an_edited_schedule_or_a_bad_grid_is_refused_naming_the_node_or_key() {
    let root = std::env::temp_dir().join(format!("tau-setup-schedule-bad-{}", std::process::id()));
    type Edit = Box<dyn FnOnce(&mut Value)>;
    let flip = |g: &mut Value| {
        for row in g["schedule"]["nodes"][5]["L"].as_array_mut().unwrap() {
            for x in &mut row.as_array_mut().unwrap()[6..12] {
                *x = Value::from(-x.as_f64().unwrap());
            }
        }
    };
    let cases: Vec<(&str, Edit, &str)> = vec![
        // Positive feedback on the angles at one node: its loop diverges (the node still claims 0.99).
        ("node-unstable", Box::new(flip), "schedule node 5: the loop its gains close on the model's linearization at"),
        ("axis-moved", Box::new(|g| g["schedule"]["x_m"][1] = Value::from(0.5)), "`x_m`: must be the 3 positions"),
        (
            "node-moved",
            Box::new(|g| g["schedule"]["nodes"][7]["operating_point"]["tcp_position_m"][2] = Value::from(0.0)),
            "node 7 (grid [1, 2, 0]): was designed at",
        ),
        (
            "node-dropped",
            Box::new(|g| {
                g["schedule"]["nodes"].as_array_mut().unwrap().pop();
            }),
            "`nodes`: has 26 designs, the grid needs 27",
        ),
        ("schedule-removed", Box::new(|g| g["schedule"] = Value::Null), "but the file has no gain schedule"),
    ];
    for (name, edit, expect) in cases {
        let path = fixture(&root.join(name), 3, edit);
        let err = Setup::load(&path).expect_err(&format!("{name} must be refused")).to_string();
        assert!(err.contains("gains.json"), "{name}: names the gain file: {err}");
        assert!(err.contains(expect), "{name}:\n  expected: {expect}\n  got:      {err}");
        assert!(err.contains("tau design"), "{name}: says how to fix it: {err}");
    }
    // One point per axis is no grid: the configuration is refused at its key.
    let path = fixture(&root.join("one"), 1, |_| {});
    let err = Config::load(&path).expect_err("1 point per axis").to_string();
    assert!(err.contains("control.schedule_points_per_axis") && err.contains("got 1"), "{err}");
    let _ = std::fs::remove_dir_all(&root);
}

/// The cell check sees an unstable blend: a schedule whose every node feeds the angles back with the wrong sign
/// (the committed design, its angle columns negated) fails at every cell centre, where the good one passes.
#[test]
fn the_cell_check_fails_a_blend_that_does_not_stabilise() {
    let setup = Setup::load(&repo().join("config/tau.toml")).expect("committed configuration");
    let axes = tau_design::schedule_axes(&setup.config, 2);
    let good = (setup.gains.law.clone(), setup.gains.observer.clone());
    let mut flipped = good.clone();
    for row in &mut flipped.0.l {
        for v in &mut row[6..12] {
            *v = -*v;
        }
    }
    for (nodes, stable) in [(vec![good; 8], true), (vec![flipped; 8], false)] {
        let schedule = tau_law::Schedule::new(axes.clone(), &nodes).expect("valid tables");
        let cells = tau_setup::schedule::check_cells(&setup.config, &setup.model, &schedule, &setup.gains, 2).unwrap();
        assert_eq!(cells.len(), 1);
        assert_eq!(cells[0].spectral_radius <= cells[0].spectral_radius_max, stable, "{:?}", cells[0]);
    }
}
