//! States as JSON lines and CSV rows, for scripts. Field names and units are those of `docs/ipc.md`.

use std::io::Write;

use anyhow::Result;
use serde_json::json;
use tau_ipc::State;
use tau_ipc::state::{PHASE_NAMES, fault_name, mode_name};

/// Where states go.
pub enum Sink<W: Write> {
    /// One JSON object per line.
    Json(W),
    /// One CSV row per state.
    Csv(W),
}

impl<W: Write> Sink<W> {
    /// Writes one state.
    pub fn write(&mut self, s: &State) -> std::io::Result<()> {
        match self {
            Sink::Json(w) => writeln!(w, "{}", to_json(s)),
            Sink::Csv(w) => writeln!(w, "{}", csv_row(s)),
        }
    }

    /// Flushes.
    pub fn flush(&mut self) -> Result<()> {
        match self {
            Sink::Json(w) | Sink::Csv(w) => w.flush()?,
        }
        Ok(())
    }
}

/// A state as a JSON object.
pub fn to_json(s: &State) -> serde_json::Value {
    let phases: serde_json::Map<String, serde_json::Value> =
        PHASE_NAMES.iter().zip(s.phase_ns).map(|(n, v)| (n.to_string(), json!(v))).collect();
    json!({
        "cycle": s.cycle,
        "t_ns": s.t_ns,
        "mode": mode_name(s.mode).unwrap_or("unknown"),
        "fault": if s.fault_cause == 0 { None } else { fault_name(s.fault_cause, s.fault_detail) },
        "contact": s.contact(),
        "q_rad": s.q_rad,
        "qd_rad_per_s": s.qd_rad_per_s,
        "tcp_position_m": s.tcp_position_m,
        "tcp_rpy_rad": s.tcp_rpy_rad,
        "tcp_velocity_m_per_s": s.tcp_velocity_m_per_s,
        "reference_position_m": s.reference_position_m,
        "torque_nm": s.torque_nm,
        "torque_scale": s.torque_scale,
        "penetration_m": s.penetration_m,
        "force_n": s.force_n,
        "fk_iterations": s.fk_iterations,
        "fk_residual_m": s.fk_residual_m,
        "condition": s.condition,
        "overruns": s.overruns,
        "ring_dropped": s.ring_dropped,
        "phase_ns": phases,
    })
}

fn columns(name: &str, n: usize) -> impl Iterator<Item = String> + '_ {
    (0..n).map(move |i| format!("{name}_{i}"))
}

/// The CSV header line.
pub fn csv_header() -> String {
    let mut cols: Vec<String> =
        ["cycle", "t_ns", "mode", "fault_cause", "fault_detail", "contact"].map(String::from).to_vec();
    cols.extend(columns("q_rad", 6));
    cols.extend(columns("qd_rad_per_s", 6));
    cols.extend(columns("tcp_position_m", 3));
    cols.extend(columns("tcp_rpy_rad", 3));
    cols.extend(columns("torque_nm", 6));
    cols.extend(["penetration_m".to_string()]);
    cols.extend(columns("force_n", 3));
    cols.extend(["overruns", "ring_dropped"].map(String::from));
    cols.extend(PHASE_NAMES.iter().map(|p| format!("{p}_ns")));
    cols.join(",")
}

/// One CSV row (`{:?}` of an f64 is its shortest exact form).
pub fn csv_row(s: &State) -> String {
    let mut cells: Vec<String> = vec![
        s.cycle.to_string(),
        s.t_ns.to_string(),
        s.mode.to_string(),
        s.fault_cause.to_string(),
        s.fault_detail.to_string(),
        u8::from(s.contact()).to_string(),
    ];
    let f = |v: &[f64]| v.iter().map(|x| format!("{x:?}")).collect::<Vec<_>>();
    cells.extend(f(&s.q_rad));
    cells.extend(f(&s.qd_rad_per_s));
    cells.extend(f(&s.tcp_position_m));
    cells.extend(f(&s.tcp_rpy_rad));
    cells.extend(f(&s.torque_nm));
    cells.extend(f(&[s.penetration_m]));
    cells.extend(f(&s.force_n));
    cells.extend([s.overruns.to_string(), s.ring_dropped.to_string()]);
    cells.extend(s.phase_ns.iter().map(u32::to_string));
    cells.join(",")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_rows_have_as_many_cells_as_the_header() {
        let s = State { cycle: 9, mode: 4, fault_cause: 5, fault_detail: 1, ..Default::default() };
        assert_eq!(csv_header().split(',').count(), csv_row(&s).split(',').count());
        assert!(csv_row(&s).starts_with("9,0,4,5,1,0,"));
    }

    #[test]
    fn json_names_the_mode_and_the_fault() {
        let s = State { cycle: 3, mode: 4, fault_cause: 6, fault_detail: 2, ..Default::default() };
        let v = to_json(&s);
        assert_eq!(v["mode"], "fault");
        assert_eq!(v["fault"], "joint 3 too fast");
        assert_eq!(v["phase_ns"]["wakeup"], 0);
        assert_eq!(to_json(&State::default())["fault"], serde_json::Value::Null);
    }
}
