//! Invariants of the real-time code kept by reading its source: `tau-loop` takes no lock, does not log or
//! print, does not sleep, and spawns no thread. (That it cannot log at all is kept by its dependencies:
//! `tau-device` and `rtrb`, the ring, which has no dependencies and neither logs nor locks; that its cycle does
//! not allocate is proven by `taud`'s counting-allocator test.)
//!
//! Not here: style checks of other crates.

use std::path::Path;

const FORBIDDEN: [&str; 10] = [
    "Mutex",
    "RwLock",
    "Condvar",
    "Barrier",
    "println!",
    "eprintln!",
    "tracing",
    "thread::sleep",
    "thread::spawn",
    "std::fs",
];

#[test]
fn the_loop_source_takes_no_lock_logs_nothing_and_never_sleeps() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut checked = 0;
    for entry in std::fs::read_dir(&src).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        // Unit tests may use threads (the ring's stress test); only the code above them counts.
        let code = text.split("#[cfg(test)]").next().unwrap();
        for word in FORBIDDEN {
            for (n, line) in code.lines().enumerate() {
                let line = line.split("//").next().unwrap();
                assert!(!line.contains(word), "{}:{}: `{word}` in real-time code", path.display(), n + 1);
            }
        }
        checked += 1;
    }
    assert!(checked >= 10, "all source files were read");
}

#[test]
fn the_loop_depends_on_nothing_that_could_log_or_lock() {
    let manifest = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.toml")).unwrap();
    let deps = manifest.split("[dependencies]").nth(1).unwrap().split("\n[").next().unwrap();
    let names: Vec<&str> =
        deps.lines().filter_map(|l| l.split('=').next()).map(str::trim).filter(|n| !n.is_empty()).collect();
    assert_eq!(names, vec!["tau-device", "rtrb"]);
}
