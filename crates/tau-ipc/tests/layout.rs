//! The payload layouts in `docs/ipc.md` are the Rust ones: every row of the documented tables (offset, size,
//! field) equals the struct's, in order, and the totals match.

use tau_ipc::state::{Layout, STATE_BYTES, STATE_LAYOUT, STATS_BYTES, STATS_LAYOUT};

/// Rows (offset, size, field) of the table that follows `<!-- layout: NAME -->`.
fn documented(doc: &str, name: &str) -> Vec<(usize, usize, String)> {
    let marker = format!("<!-- layout: {name} -->");
    let start = doc.find(&marker).unwrap_or_else(|| panic!("docs/ipc.md has no {marker}"));
    doc[start + marker.len()..]
        .lines()
        .skip_while(|l| l.trim().is_empty())
        .take_while(|l| l.starts_with('|'))
        .skip(2) // header and separator
        .map(|l| {
            let cells: Vec<&str> = l.split('|').map(str::trim).collect();
            let num = |i: usize| cells[i].parse::<usize>().unwrap_or_else(|e| panic!("{l}: cell {i}: {e}"));
            (num(1), num(2), cells[3].trim_matches('`').to_string())
        })
        .collect()
}

fn check(name: &str, layout: Layout, size: usize) {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/ipc.md")).unwrap();
    let rows = documented(&doc, name);
    let rust: Vec<(usize, usize, String)> = layout.iter().map(|&(f, o, s)| (o, s, f.to_string())).collect();
    assert_eq!(rows, rust, "docs/ipc.md's {name} table differs from the Rust struct");
    assert!(doc.contains(&format!("Total {size} bytes.")), "docs/ipc.md must state the {name} size {size}");
}

#[test]
fn state_table_matches_the_struct() {
    check("State", STATE_LAYOUT, STATE_BYTES);
}

#[test]
fn stats_table_matches_the_struct() {
    check("Stats", STATS_LAYOUT, STATS_BYTES);
}

#[test]
fn command_payload_sizes_are_the_documented_ones() {
    assert_eq!(std::mem::size_of::<tau_ipc::CommandRequest>(), 72);
    assert_eq!(std::mem::size_of::<tau_ipc::CommandResponse>(), 264);
    assert_eq!(std::mem::offset_of!(tau_ipc::CommandRequest, value), 64);
    assert_eq!(std::mem::offset_of!(tau_ipc::CommandResponse, message), 24);
}
