//! The daemon's own configuration sections — `[rt]` and `[safety]` — read from the same file as `tau-config`'s
//! sections: raw serde types (unknown keys rejected, every key optional with a documented default) lowered into
//! validated [`Settings`]. A rejection is a [`SettingsError`] naming file, line, column and key, printed like
//! `tau_config::ConfigError`. The loop period (`[control] period_s`, the period the LQR was designed for) and the
//! torque limits (`[limits] torque_nm_max`) are `tau-config`'s and are not repeated here.
//!
//! ```toml
//! [rt]
//! priority = 80                 # SCHED_FIFO priority of the loop thread, 1 ..= 98
//! # cpu = 1                     # pin the loop thread to this CPU (default: not pinned)
//! required = true               # refuse to run without SCHED_FIFO + locked memory (false: run degraded)
//! stack_bytes = 524288          # loop thread stack (bytes), 64 KiB ..= 64 MiB
//! prefault_stack_bytes = 262144 # stack touched before the first cycle (bytes), <= stack_bytes - 64 KiB
//! ring_capacity = 4096          # cycle records buffered towards the non-real-time side, 16 ..= 1048576
//!
//! [safety]
//! joint_rad_min = [-1.6, -1.6, -1.6, -1.6, -1.6, -1.6]  # joint range (rad)                   [assumed]
//! joint_rad_max = [1.6, 1.6, 1.6, 1.6, 1.6, 1.6]        # each above its minimum             [assumed]
//! joint_velocity_rad_per_s_max = [10.0, 10.0, 10.0, 10.0, 10.0, 10.0]  # (rad/s), > 0         [assumed]
//! tcp_velocity_m_per_s_max = 1.0  # TCP linear speed limit (m/s), > 0                          [assumed]
//! workspace_margin_m = 0.005      # slack around the [workspace] box before a fault (m), >= 0
//! soft_start_s = 1.0              # torque limits ramp from 0 to full after each arming (s), 0 ..= 60
//! stale_cycles_max = 3            # cycles without a new encoder sample tolerated, 0 ..= 1000
//! encoder_jump_rad_max = 0.05     # largest plausible joint change per cycle (rad), > 0
//! overruns_max = 5                # this many deadline overruns ...,  1 ..= 64
//! overrun_window_cycles = 1000    # ... within this many cycles are a fault, >= overruns_max
//! still_rad_per_s_max = 0.05      # joint speed below which the device is still (rad/s), > 0
//! still_cycles = 200              # still this long before a fault may be cleared (cycles), 1 ..= 100000
//! auto_arm = false                # arm by itself after start and after a cleared fault (else: command)
//! ```
//!
//! Not here: the kinematic, dynamic and control configuration (`tau-config`), which reads the same file with
//! these tables blanked out ([`strip_own_tables`]) so that its line numbers stay right.

use std::ops::Range;
use std::path::Path;

use serde::Deserialize;
use tau_device::JOINTS;
use tau_loop::{LoopSettings, SafetyLimits, WorkspaceBox};
use toml::Spanned;

/// The top-level tables this module owns.
pub const OWN_TABLES: [&str; 2] = ["rt", "safety"];

/// A rejected setting: the same error (file, line, column, key, message) as the rest of the configuration.
pub type SettingsError = tau_config::ConfigError;

/// `[rt]`, validated.
#[derive(Clone, Debug, PartialEq)]
pub struct RtSettings {
    /// SCHED_FIFO priority (1..=98).
    pub priority: u8,
    /// CPU to pin the loop thread to.
    pub cpu: Option<usize>,
    /// Refuse to run without the real-time set-up.
    pub required: bool,
    /// Loop thread stack (bytes).
    pub stack_bytes: usize,
    /// Stack touched before the first cycle (bytes).
    pub prefault_stack_bytes: usize,
    /// Capacity of the record ring.
    pub ring_capacity: usize,
}

/// `[safety]`, validated.
#[derive(Clone, Debug, PartialEq)]
pub struct Safety {
    /// Lower joint limits (rad).
    pub joint_rad_min: [f64; JOINTS],
    /// Upper joint limits (rad).
    pub joint_rad_max: [f64; JOINTS],
    /// Joint speed limits (rad/s).
    pub joint_velocity_rad_per_s_max: [f64; JOINTS],
    /// TCP linear speed limit (m/s).
    pub tcp_velocity_m_per_s_max: f64,
    /// Slack around the workspace box (m).
    pub workspace_margin_m: f64,
    /// Soft-start duration (s).
    pub soft_start_s: f64,
    /// Tolerated cycles without a new sample.
    pub stale_cycles_max: u32,
    /// Largest plausible joint change per cycle (rad).
    pub encoder_jump_rad_max: f64,
    /// Overruns within the window that make a fault.
    pub overruns_max: u32,
    /// The overrun window (cycles).
    pub overrun_window_cycles: u64,
    /// Stillness threshold (rad/s).
    pub still_rad_per_s_max: f64,
    /// Still cycles needed to clear a fault.
    pub still_cycles: u32,
    /// Arm by itself.
    pub auto_arm: bool,
}

/// The daemon's settings.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// `[rt]`.
    pub rt: RtSettings,
    /// `[safety]`.
    pub safety: Safety,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            rt: RtSettings {
                priority: 80,
                cpu: None,
                required: true,
                stack_bytes: 512 * 1024,
                prefault_stack_bytes: 256 * 1024,
                ring_capacity: 4096,
            },
            safety: Safety {
                joint_rad_min: [-1.6; JOINTS],
                joint_rad_max: [1.6; JOINTS],
                joint_velocity_rad_per_s_max: [10.0; JOINTS],
                tcp_velocity_m_per_s_max: 1.0,
                workspace_margin_m: 0.005,
                soft_start_s: 1.0,
                stale_cycles_max: 3,
                encoder_jump_rad_max: 0.05,
                overruns_max: 5,
                overrun_window_cycles: 1000,
                still_rad_per_s_max: 0.05,
                still_cycles: 200,
                auto_arm: false,
            },
        }
    }
}

impl Settings {
    /// Reads the daemon's tables from configuration text (other tables are ignored); `file` names it in errors.
    pub fn parse(text: &str, file: &Path) -> Result<Settings, SettingsError> {
        let at = |span: Option<Range<usize>>, key: &str, message: String| SettingsError {
            file: file.to_path_buf(),
            position: span.map(|s| line_col(text, s.start)),
            key: key.to_string(),
            message,
        };
        let raw: RawFile = toml::from_str(text).map_err(|e| {
            let field = e.message().split('`').nth(1).filter(|_| e.message().contains("unknown field"));
            let key = match (field, e.span()) {
                (Some(f), Some(span)) => table_at(text, span.start).map_or(f.to_string(), |t| format!("{t}.{f}")),
                _ => String::new(),
            };
            at(e.span(), &key, e.message().trim().to_string())
        })?;
        lower(&raw, &|span, key, message| at(Some(span), key, message))
    }

    /// The loop's settings, with the period, torque limits and workspace box from the rest of the configuration.
    pub fn loop_settings(&self, period_ns: u64, torque_nm_max: [f64; JOINTS], workspace: WorkspaceBox) -> LoopSettings {
        let s = &self.safety;
        LoopSettings {
            period_ns,
            torque_nm_max,
            soft_start_ns: (s.soft_start_s * 1e9).round() as u64,
            auto_arm: s.auto_arm,
            safety: SafetyLimits {
                period_s: period_ns as f64 * 1e-9,
                stale_cycles_max: s.stale_cycles_max,
                encoder_jump_rad_max: s.encoder_jump_rad_max,
                joint_rad_min: s.joint_rad_min,
                joint_rad_max: s.joint_rad_max,
                joint_velocity_rad_per_s_max: s.joint_velocity_rad_per_s_max,
                tcp_velocity_m_per_s_max: s.tcp_velocity_m_per_s_max,
                workspace,
                workspace_margin_m: s.workspace_margin_m,
                overruns_max: s.overruns_max,
                overrun_window_cycles: s.overrun_window_cycles,
                still_rad_per_s_max: s.still_rad_per_s_max,
                still_cycles: s.still_cycles,
            },
        }
    }
}

/// 1-based (line, column) of `key` in `[table]` (first occurrence), for errors about keys other modules own.
pub fn key_position(text: &str, table: &str, key: &str) -> Option<(usize, usize)> {
    let mut current = None;
    for (n, line) in text.lines().enumerate() {
        if let Some(name) = header_name(line) {
            current = Some(name);
            continue;
        }
        let t = line.trim_start();
        if current == Some(table) && t.strip_prefix(key).is_some_and(|rest| rest.trim_start().starts_with('=')) {
            return Some((n + 1, line.len() - t.len() + 1));
        }
    }
    None
}

fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// Replaces the daemon's tables (`[rt]`, `[limits]`, `[safety]` and their sub-tables) with empty lines, so
/// that `tau-config`, which rejects unknown keys, can read the rest with unchanged line numbers. Tables are
/// recognised by their header lines; write the daemon's keys under a header, not as dotted top-level keys.
pub fn strip_own_tables(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut own = false;
    for line in text.split_inclusive('\n') {
        if let Some(name) = header_name(line) {
            own = OWN_TABLES.contains(&name);
        }
        if own {
            out.extend(line.chars().filter(|&c| c == '\n'));
        } else {
            out.push_str(line);
        }
    }
    out
}

/// The table whose header precedes `offset` (its first key).
fn table_at(text: &str, offset: usize) -> Option<&str> {
    text[..offset.min(text.len())].lines().rev().find_map(header_name)
}

/// The first key of a `[table]` or `[[array]]` header line.
fn header_name(line: &str) -> Option<&str> {
    let t = line.trim_start();
    let inner = t.strip_prefix("[[").or_else(|| t.strip_prefix('['))?;
    let end = inner.find(']')?;
    let rest = inner[end..].trim_start_matches(']').trim();
    if !(rest.is_empty() || rest.starts_with('#')) {
        return None;
    }
    let path = &inner[..end];
    if !path.chars().all(|c| c.is_ascii_alphanumeric() || "_-. \"".contains(c)) {
        return None;
    }
    let first = path.split('.').next()?.trim().trim_matches('"');
    first.chars().all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-').then_some(first).filter(|f| !f.is_empty())
}

// ---- raw ----

#[derive(Debug, Default, Deserialize)]
struct RawFile {
    #[serde(default)]
    rt: RawRt,
    #[serde(default)]
    safety: RawSafety,
}

type S<T> = Option<Spanned<T>>;

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRt {
    priority: S<u64>,
    cpu: S<u64>,
    required: S<bool>,
    stack_bytes: S<u64>,
    prefault_stack_bytes: S<u64>,
    ring_capacity: S<u64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSafety {
    joint_rad_min: S<[f64; JOINTS]>,
    joint_rad_max: S<[f64; JOINTS]>,
    joint_velocity_rad_per_s_max: S<[f64; JOINTS]>,
    tcp_velocity_m_per_s_max: S<f64>,
    workspace_margin_m: S<f64>,
    soft_start_s: S<f64>,
    stale_cycles_max: S<u64>,
    encoder_jump_rad_max: S<f64>,
    overruns_max: S<u64>,
    overrun_window_cycles: S<u64>,
    still_rad_per_s_max: S<f64>,
    still_cycles: S<u64>,
    auto_arm: S<bool>,
}

// ---- lowering ----

type Reject<'a> = &'a dyn Fn(Range<usize>, &str, String) -> SettingsError;

/// An integer in `lo..=hi`, or the default.
fn int<T: TryFrom<u64> + Copy + Into<u64>>(
    v: &S<u64>,
    key: &str,
    lo: u64,
    hi: u64,
    default: T,
    reject: Reject<'_>,
) -> Result<T, SettingsError> {
    let Some(v) = v else { return Ok(default) };
    let x = *v.get_ref();
    if !(lo..=hi).contains(&x) {
        return Err(reject(v.span(), key, format!("{x} is out of range; allowed {lo} ..= {hi}")));
    }
    T::try_from(x).map_err(|_| reject(v.span(), key, format!("{x} is out of range")))
}

/// A finite number with `ok(x)`, or the default.
fn num(
    v: &S<f64>,
    key: &str,
    what: &str,
    ok: fn(f64) -> bool,
    default: f64,
    reject: Reject<'_>,
) -> Result<f64, SettingsError> {
    let Some(v) = v else { return Ok(default) };
    let x = *v.get_ref();
    if !(x.is_finite() && ok(x)) {
        return Err(reject(v.span(), key, format!("{x} is not allowed; must be {what}")));
    }
    Ok(x)
}

/// Six finite numbers, each with `ok(x)`, or the default.
fn six(
    v: &S<[f64; JOINTS]>,
    key: &str,
    what: &str,
    ok: fn(f64) -> bool,
    default: [f64; JOINTS],
    reject: Reject<'_>,
) -> Result<[f64; JOINTS], SettingsError> {
    let Some(v) = v else { return Ok(default) };
    let a = *v.get_ref();
    if let Some(j) = a.iter().position(|&x| !(x.is_finite() && ok(x))) {
        return Err(reject(v.span(), key, format!("joint {}: {} is not allowed; must be {what}", j + 1, a[j])));
    }
    Ok(a)
}

fn span_of<T>(v: &S<T>, fallback: Range<usize>) -> Range<usize> {
    v.as_ref().map_or(fallback, Spanned::span)
}

fn lower(raw: &RawFile, reject: Reject<'_>) -> Result<Settings, SettingsError> {
    let d = Settings::default();
    let (r, s) = (&raw.rt, &raw.safety);
    let positive = |x: f64| x > 0.0;
    let any = |_: f64| true;

    let stack_bytes: u64 = int(&r.stack_bytes, "rt.stack_bytes", 64 * 1024, 64 << 20, d.rt.stack_bytes as u64, reject)?;
    let prefault: u64 =
        int(&r.prefault_stack_bytes, "rt.prefault_stack_bytes", 0, 64 << 20, d.rt.prefault_stack_bytes as u64, reject)?;
    if prefault + 64 * 1024 > stack_bytes {
        let span = span_of(&r.prefault_stack_bytes, span_of(&r.stack_bytes, 0..0));
        return Err(reject(
            span,
            "rt.prefault_stack_bytes",
            format!(
                "{prefault} leaves less than 64 KiB of the {stack_bytes}-byte stack untouched; lower it or raise rt.stack_bytes"
            ),
        ));
    }
    let rt = RtSettings {
        priority: int::<u8>(&r.priority, "rt.priority", 1, 98, d.rt.priority, reject)?,
        cpu: match &r.cpu {
            None => None,
            Some(_) => Some(int::<u64>(&r.cpu, "rt.cpu", 0, 1023, 0, reject)? as usize),
        },
        required: r.required.as_ref().map_or(d.rt.required, |v| *v.get_ref()),
        stack_bytes: stack_bytes as usize,
        prefault_stack_bytes: prefault as usize,
        ring_capacity: int::<u64>(&r.ring_capacity, "rt.ring_capacity", 16, 1 << 20, d.rt.ring_capacity as u64, reject)?
            as usize,
    };

    let ds = &d.safety;
    let joint_rad_min = six(&s.joint_rad_min, "safety.joint_rad_min", "finite", any, ds.joint_rad_min, reject)?;
    let joint_rad_max = six(&s.joint_rad_max, "safety.joint_rad_max", "finite", any, ds.joint_rad_max, reject)?;
    if let Some(j) = (0..JOINTS).find(|&j| joint_rad_min[j] >= joint_rad_max[j]) {
        let span = span_of(&s.joint_rad_max, span_of(&s.joint_rad_min, 0..0));
        return Err(reject(
            span,
            "safety.joint_rad_max",
            format!(
                "joint {}: the maximum {} rad is not above the minimum {} rad",
                j + 1,
                joint_rad_max[j],
                joint_rad_min[j]
            ),
        ));
    }
    let overruns_max: u32 = int(
        &s.overruns_max,
        "safety.overruns_max",
        1,
        u64::from(tau_loop::detect::OVERRUNS_MAX_LIMIT),
        ds.overruns_max,
        reject,
    )?;
    let safety = Safety {
        joint_rad_min,
        joint_rad_max,
        joint_velocity_rad_per_s_max: six(
            &s.joint_velocity_rad_per_s_max,
            "safety.joint_velocity_rad_per_s_max",
            "> 0",
            positive,
            ds.joint_velocity_rad_per_s_max,
            reject,
        )?,
        tcp_velocity_m_per_s_max: num(
            &s.tcp_velocity_m_per_s_max,
            "safety.tcp_velocity_m_per_s_max",
            "> 0",
            positive,
            ds.tcp_velocity_m_per_s_max,
            reject,
        )?,
        workspace_margin_m: num(
            &s.workspace_margin_m,
            "safety.workspace_margin_m",
            ">= 0",
            |x| x >= 0.0,
            ds.workspace_margin_m,
            reject,
        )?,
        soft_start_s: num(
            &s.soft_start_s,
            "safety.soft_start_s",
            "in 0 ..= 60",
            |x| (0.0..=60.0).contains(&x),
            ds.soft_start_s,
            reject,
        )?,
        stale_cycles_max: int(&s.stale_cycles_max, "safety.stale_cycles_max", 0, 1000, ds.stale_cycles_max, reject)?,
        encoder_jump_rad_max: num(
            &s.encoder_jump_rad_max,
            "safety.encoder_jump_rad_max",
            "> 0",
            positive,
            ds.encoder_jump_rad_max,
            reject,
        )?,
        overruns_max,
        overrun_window_cycles: int(
            &s.overrun_window_cycles,
            "safety.overrun_window_cycles",
            u64::from(overruns_max),
            10_000_000,
            ds.overrun_window_cycles.max(u64::from(overruns_max)),
            reject,
        )?,
        still_rad_per_s_max: num(
            &s.still_rad_per_s_max,
            "safety.still_rad_per_s_max",
            "> 0",
            positive,
            ds.still_rad_per_s_max,
            reject,
        )?,
        still_cycles: int(&s.still_cycles, "safety.still_cycles", 1, 100_000, ds.still_cycles, reject)?,
        auto_arm: s.auto_arm.as_ref().map_or(ds.auto_arm, |v| *v.get_ref()),
    };
    Ok(Settings { rt, safety })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Settings, String> {
        Settings::parse(text, Path::new("t.toml")).map_err(|e| e.to_string())
    }

    /// Every rejection, with the message it must give (file:line:column: `key`: …).
    #[test]
    fn rejections_name_file_line_and_key() {
        for (text, expected) in [
            ("[rt]\npriority = 99\n", "t.toml:2:12: `rt.priority`: 99 is out of range; allowed 1 ..= 98"),
            ("[rt]\nring_capacity = 8\n", "t.toml:2:17: `rt.ring_capacity`: 8 is out of range; allowed 16 ..= 1048576"),
            ("[rt]\nprioity = 80\n", "t.toml:2:1: `rt.prioity`: unknown field `prioity`"),
            ("[rt]\npriority = \"high\"\n", "t.toml:2:12: invalid type: string \"high\", expected u64"),
            (
                "[rt]\nstack_bytes = 131072\nprefault_stack_bytes = 131072\n",
                "t.toml:3:24: `rt.prefault_stack_bytes`: 131072 leaves less than 64 KiB",
            ),
            (
                "[safety]\njoint_velocity_rad_per_s_max = [1, 1, 0, 1, 1, 1]\n",
                "t.toml:2:32: `safety.joint_velocity_rad_per_s_max`: joint 3: 0 is not allowed; must be > 0",
            ),
            (
                "[safety]\njoint_rad_min = [0, 0, 0, 0, 0, 0]\njoint_rad_max = [1, 1, 1, -1, 1, 1]\n",
                "t.toml:3:17: `safety.joint_rad_max`: joint 4: the maximum -1 rad is not above the minimum 0 rad",
            ),
            ("[safety]\njoint_rad_max = [1, 1, 1]\n", "t.toml:2:17: invalid length 3, expected an array of length 6"),
            (
                "[safety]\nsoft_start_s = nan\n",
                "t.toml:2:16: `safety.soft_start_s`: NaN is not allowed; must be in 0 ..= 60",
            ),
            (
                "[safety]\noverruns_max = 65\n",
                "t.toml:2:16: `safety.overruns_max`: 65 is out of range; allowed 1 ..= 64",
            ),
            (
                "[safety]\noverruns_max = 10\noverrun_window_cycles = 5\n",
                "t.toml:3:25: `safety.overrun_window_cycles`: 5 is out of range; allowed 10 ..= 10000000",
            ),
            (
                "[safety]\nworkspace_margin_m = -0.1\n",
                "t.toml:2:22: `safety.workspace_margin_m`: -0.1 is not allowed; must be >= 0",
            ),
        ] {
            let got = parse(text).expect_err(text);
            assert!(got.starts_with(expected), "{text:?}\n  got:      {got}\n  expected: {expected}");
        }
    }

    #[test]
    fn defaults_and_overrides() {
        assert_eq!(parse("").unwrap(), Settings::default());
        assert_eq!(parse("[geometry]\nanything = 1\n").unwrap(), Settings::default(), "other tables are not ours");
        let s = parse("[rt]\npriority = 70\ncpu = 1\nrequired = false\n[safety]\nauto_arm = true\n").unwrap();
        assert_eq!((s.rt.priority, s.rt.cpu, s.rt.required, s.safety.auto_arm), (70, Some(1), false, true));
        let l = s.loop_settings(
            1_000_000,
            [1.5; JOINTS],
            WorkspaceBox { center_m: [0.1, 0.0, 0.0], half_extent_m: [0.02; 3] },
        );
        assert_eq!((l.period_ns, l.soft_start_ns, l.safety.period_s), (1_000_000, 1_000_000_000, 1e-3));
        assert_eq!(parse("[limits]\ntorque_nm_max = 1\n").unwrap(), Settings::default(), "[limits] is tau-config's");
    }

    #[test]
    fn own_tables_are_blanked_with_line_numbers_kept() {
        let text = "# c\n[rt]\npriority = 80\n[geometry]\na = 1\n[safety]\nx = [\n  1,\n]\n[rt.sub]\ny = 2\n[[geometry.chain]]\nb = 2\n[limits]\nc = 3\n";
        let stripped = strip_own_tables(text);
        assert_eq!(stripped, "# c\n\n\n[geometry]\na = 1\n\n\n\n\n\n\n[[geometry.chain]]\nb = 2\n[limits]\nc = 3\n");
        assert_eq!(key_position(text, "limits", "c"), Some((15, 1)));
        assert_eq!(key_position(text, "geometry", "c"), None);
        assert_eq!(stripped.lines().count(), text.lines().count());
        assert_eq!(header_name("  [ rt ] # x\n"), Some("rt"));
        assert_eq!(header_name("[1.0, 2.0]\n"), None);
        assert_eq!(header_name("[\"safety\".x]\n"), Some("safety"));
    }
}
