//! Scenario files: the committed `config/scenarios/*.toml` load; every fixture in
//! `tests/configs/invalid-scenarios/` (a committed scenario with one mistake) is rejected with exactly the message
//! on its second line (`# expect: …`), which names the file, line, column and key.
//!
//! Not here: the per-check messages on small snippets (`scenario` module's unit tests), running scenarios
//! (`tau-cosim`'s tests).

use std::path::{Path, PathBuf};

use tau_setup::Scenario;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn toml_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|entry| entry.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

#[test]
fn every_invalid_scenario_fixture_is_rejected_with_its_message() {
    let dir = repo().join("tests/configs/invalid-scenarios");
    let mut wrong = Vec::new();
    let files = toml_files(&dir);
    for path in &files {
        let text = std::fs::read_to_string(path).unwrap();
        let expect = text.lines().nth(1).and_then(|l| l.strip_prefix("# expect: ")).unwrap_or_else(|| {
            panic!("{}: line 2 must be `# expect: …`", path.display());
        });
        let shown = Scenario::load(path).expect_err(&format!("{} must be rejected", path.display())).to_string();
        if shown != format!("{}/{expect}", dir.display()) {
            wrong.push(format!("{}:\n  expected: {expect}\n  got:      {shown}", path.display()));
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    assert!(files.len() >= 10, "only {} fixtures", files.len());
}

#[test]
fn committed_scenarios_load() {
    let files = toml_files(&repo().join("config/scenarios"));
    for path in &files {
        let scenario = Scenario::load(path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(path.file_stem().and_then(|s| s.to_str()), Some(scenario.name.as_str()), "{}", path.display());
    }
    assert!(files.len() >= 6, "only {} scenarios", files.len());
}
