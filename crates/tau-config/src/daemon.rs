//! The daemon's sections of the configuration — `[rt]`, `[safety]`, `[device]` and `[[wall]]` — lowered from the
//! raw types of `raw.rs` into validated settings. Every key is optional with a documented default (the shipped
//! `config/tau.toml` documents each one); a rejection names the file, line and key like every other section.
//! The loop period (`[control] period_s`) and the torque limits (`[limits] torque_nm_max`) are not repeated here.
//!
//! Not here: what the daemon does with them (`taud`: the loop's `LoopSettings`, the simulated device).

use std::path::PathBuf;

use crate::ConfigError;
use crate::error::{SourceMap, num, num_mm};
use crate::raw::{RawDevice, RawDeviceKind, RawRt, RawSafety, RawWall};

type Result<T> = std::result::Result<T, ConfigError>;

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

impl Default for RtSettings {
    fn default() -> Self {
        RtSettings {
            priority: 80,
            cpu: None,
            required: true,
            stack_bytes: 512 * 1024,
            prefault_stack_bytes: 256 * 1024,
            ring_capacity: 4096,
        }
    }
}

/// `[safety]`, validated.
#[derive(Clone, Debug, PartialEq)]
pub struct Safety {
    /// Lower joint limits (rad).
    pub joint_rad_min: [f64; 6],
    /// Upper joint limits (rad).
    pub joint_rad_max: [f64; 6],
    /// Joint speed limits (rad/s).
    pub joint_velocity_rad_per_s_max: [f64; 6],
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

impl Default for Safety {
    fn default() -> Self {
        Safety {
            joint_rad_min: [-1.6; 6],
            joint_rad_max: [1.6; 6],
            joint_velocity_rad_per_s_max: [10.0; 6],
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
        }
    }
}

/// The shortest wall normal `tau_haptics::Wall::new` accepts (it normalises it; shorter has no direction).
const WALL_NORMAL_LENGTH_MIN: f64 = 1e-9;
/// The longest wall normal: near the float range a length's square overflows. The command server takes the same
/// bounds for a command's normal (`tau_ipc::command::NORMAL_LENGTH_MIN`, `NORMAL_LENGTH_MAX`).
const WALL_NORMAL_LENGTH_MAX: f64 = 1e150;

/// How deep `x_m` lies inside the wall through `point_m` with outward `normal` (m; positive inside, negative in
/// free space; `normal` of any non-zero length). The one test of "the tool starts inside a wall" for the
/// configuration's `[[wall]]` and a scenario's walls and start offset alike.
pub fn depth_inside_wall_m(x_m: [f64; 3], point_m: [f64; 3], normal: [f64; 3]) -> f64 {
    let length = normal.iter().map(|v| v * v).sum::<f64>().sqrt();
    (0..3).map(|k| normal[k] * (point_m[k] - x_m[k])).sum::<f64>() / length
}

/// What to do about a wall the tool would start inside (the configuration's and a scenario's messages).
pub const START_INSIDE_WALL_FIX: &str = "the first cycles would push the tool out with saturated torque; put the \
     surface on the far side of the start (normal · (point_offset_m − start) ≤ 0, e.g. point_offset_m = \
     [-0.01, 0, 0] with normal = [1, 0, 0]: a wall 10 mm in front of it along −x) or reverse the normal";

/// The largest `safety.overruns_max` (the loop keeps a fixed history of this many overruns).
pub const OVERRUNS_MAX_LIMIT: u32 = 64;

/// `[device.sim]`, validated. `None`: not set in the file (the scenario's `[simulation]` value, else its default).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SimDeviceSettings {
    /// The scenario file, resolved against the configuration file's folder.
    pub scenario: Option<PathBuf>,
    /// Encoder counts per joint revolution.
    pub counts_per_rev: Option<f64>,
    /// Integration steps per control period.
    pub substeps: Option<u32>,
    /// Encoders report whole counts.
    pub quantization: Option<bool>,
    /// One control period of transport delay.
    pub transport_delay: Option<bool>,
    /// The drives saturate at the torque limits.
    pub torque_saturation: Option<bool>,
}

/// `[device]`, validated: the device the daemon drives.
#[derive(Clone, Debug, PartialEq)]
pub enum DeviceSettings {
    /// The in-process simulated device.
    Sim(SimDeviceSettings),
    /// The SocketCAN device (`[device.can]`: the frame plan, its worst-case bus load within the budget).
    Can(Box<tau_protocol::CanSettings>),
}

impl Default for DeviceSettings {
    fn default() -> Self {
        DeviceSettings::Sim(SimDeviceSettings::default())
    }
}

/// `[[wall]]`, validated: a plane through `point_offset_m` (from the operating point) with outward `normal`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallSettings {
    /// A point on the surface, offset from the operating point (m).
    pub point_offset_m: [f64; 3],
    /// Outward normal (non-zero, not necessarily unit).
    pub normal: [f64; 3],
}

/// The daemon's sections, validated.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DaemonSettings {
    /// `[rt]`.
    pub rt: RtSettings,
    /// `[safety]`.
    pub safety: Safety,
    /// `[device]`.
    pub device: DeviceSettings,
    /// `[[wall]]` (empty: the scenario's walls, if any).
    pub walls: Vec<WallSettings>,
    /// `[ipc]`.
    pub ipc: crate::ipc::IpcSettings,
}

struct Lower<'a> {
    map: &'a SourceMap<'a>,
}

impl Lower<'_> {
    /// An integer in `lo..=hi`, or the default.
    fn int(&self, v: Option<u64>, key: &str, lo: u64, hi: u64, default: u64) -> Result<u64> {
        let Some(x) = v else { return Ok(default) };
        if !(lo..=hi).contains(&x) {
            return Err(self.map.error(key, format!("{x} is out of range; allowed {lo} ..= {hi}")));
        }
        Ok(x)
    }

    /// A finite number with `ok(x)`, or the default.
    fn num(&self, v: Option<f64>, key: &str, what: &str, ok: fn(f64) -> bool, default: f64) -> Result<f64> {
        let Some(x) = v else { return Ok(default) };
        if !(x.is_finite() && ok(x)) {
            return Err(self.map.error(key, format!("{} is not allowed; must be {what}", num(x))));
        }
        Ok(x)
    }

    /// Six finite numbers, each with `ok(x)`, or the default.
    fn six(
        &self,
        v: Option<[f64; 6]>,
        key: &str,
        what: &str,
        ok: fn(f64) -> bool,
        default: [f64; 6],
    ) -> Result<[f64; 6]> {
        let Some(a) = v else { return Ok(default) };
        if let Some(j) = a.iter().position(|&x| !(x.is_finite() && ok(x))) {
            return Err(self.map.error(key, format!("joint {}: {} is not allowed; must be {what}", j + 1, num(a[j]))));
        }
        Ok(a)
    }

    fn rt(&self, r: &RawRt) -> Result<RtSettings> {
        let d = RtSettings::default();
        let stack_bytes = self.int(r.stack_bytes, "rt.stack_bytes", 64 * 1024, 64 << 20, d.stack_bytes as u64)?;
        let prefault =
            self.int(r.prefault_stack_bytes, "rt.prefault_stack_bytes", 0, 64 << 20, d.prefault_stack_bytes as u64)?;
        if prefault + 64 * 1024 > stack_bytes {
            return Err(self.map.error(
                "rt.prefault_stack_bytes",
                format!(
                    "{prefault} leaves less than 64 KiB of the {stack_bytes}-byte stack untouched; lower it or raise rt.stack_bytes"
                ),
            ));
        }
        Ok(RtSettings {
            priority: self.int(r.priority, "rt.priority", 1, 98, u64::from(d.priority))? as u8,
            cpu: match r.cpu {
                None => None,
                Some(c) => Some(self.int(Some(c), "rt.cpu", 0, 1023, 0)? as usize),
            },
            required: r.required.unwrap_or(d.required),
            stack_bytes: stack_bytes as usize,
            prefault_stack_bytes: prefault as usize,
            ring_capacity: self.int(r.ring_capacity, "rt.ring_capacity", 16, 1 << 20, d.ring_capacity as u64)? as usize,
        })
    }

    fn safety(&self, s: &RawSafety) -> Result<Safety> {
        let d = Safety::default();
        let positive = |x: f64| x > 0.0;
        let any = |_: f64| true;
        let joint_rad_min = self.six(s.joint_rad_min, "safety.joint_rad_min", "finite", any, d.joint_rad_min)?;
        let joint_rad_max = self.six(s.joint_rad_max, "safety.joint_rad_max", "finite", any, d.joint_rad_max)?;
        if let Some(j) = (0..6).find(|&j| joint_rad_min[j] >= joint_rad_max[j]) {
            return Err(self.map.error(
                "safety.joint_rad_max",
                format!(
                    "joint {}: the maximum {} rad is not above the minimum {} rad",
                    j + 1,
                    num(joint_rad_max[j]),
                    num(joint_rad_min[j])
                ),
            ));
        }
        let overruns_max = self.int(
            s.overruns_max,
            "safety.overruns_max",
            1,
            u64::from(OVERRUNS_MAX_LIMIT),
            u64::from(d.overruns_max),
        )?;
        Ok(Safety {
            joint_rad_min,
            joint_rad_max,
            joint_velocity_rad_per_s_max: self.six(
                s.joint_velocity_rad_per_s_max,
                "safety.joint_velocity_rad_per_s_max",
                "> 0",
                positive,
                d.joint_velocity_rad_per_s_max,
            )?,
            tcp_velocity_m_per_s_max: self.num(
                s.tcp_velocity_m_per_s_max,
                "safety.tcp_velocity_m_per_s_max",
                "> 0",
                positive,
                d.tcp_velocity_m_per_s_max,
            )?,
            workspace_margin_m: self.num(
                s.workspace_margin_m,
                "safety.workspace_margin_m",
                ">= 0",
                |x| x >= 0.0,
                d.workspace_margin_m,
            )?,
            soft_start_s: self.num(
                s.soft_start_s,
                "safety.soft_start_s",
                "in 0 ..= 60",
                |x| (0.0..=60.0).contains(&x),
                d.soft_start_s,
            )?,
            stale_cycles_max: self.int(
                s.stale_cycles_max,
                "safety.stale_cycles_max",
                0,
                1000,
                u64::from(d.stale_cycles_max),
            )? as u32,
            encoder_jump_rad_max: self.num(
                s.encoder_jump_rad_max,
                "safety.encoder_jump_rad_max",
                "> 0",
                positive,
                d.encoder_jump_rad_max,
            )?,
            overruns_max: overruns_max as u32,
            overrun_window_cycles: self.int(
                s.overrun_window_cycles,
                "safety.overrun_window_cycles",
                overruns_max,
                10_000_000,
                d.overrun_window_cycles.max(overruns_max),
            )?,
            still_rad_per_s_max: self.num(
                s.still_rad_per_s_max,
                "safety.still_rad_per_s_max",
                "> 0",
                positive,
                d.still_rad_per_s_max,
            )?,
            still_cycles: self.int(s.still_cycles, "safety.still_cycles", 1, 100_000, u64::from(d.still_cycles))?
                as u32,
            auto_arm: s.auto_arm.unwrap_or(d.auto_arm),
        })
    }

    /// Every torque limit fits the plan's torque field: a larger limit would saturate on the wire, so the drives
    /// would apply less than the law and the safety chain believe.
    fn torques_on_the_wire(&self, can: &tau_protocol::CanSettings, torque_nm_max: &[f64; 6]) -> Result<()> {
        let wire = can.plan.torque_nm_wire_max();
        let Some(j) = (0..6).find(|&j| torque_nm_max[j] > wire[j]) else { return Ok(()) };
        let spec = can.plan.spec();
        Err(self.map.error(
            "limits.torque_nm_max",
            format!(
                "joint {}: {} N*m is beyond the CAN plan's wire range of ±{} N*m ({}-bit torque field at {} units \
                 per N*m, device.can.torque_bits and device.can.axis[{}].torque_units_per_nm); lower the limit, \
                 lower torque_units_per_nm or raise torque_bits",
                j + 1,
                num(torque_nm_max[j]),
                num(wire[j]),
                spec.torque_bits,
                num(spec.axes[j].torque_units_per_nm),
                j + 1
            ),
        ))
    }

    fn device(
        &self,
        d: &RawDevice,
        folder: &std::path::Path,
        control_period_s: f64,
        torque_nm_max: &[f64; 6],
    ) -> Result<DeviceSettings> {
        match d.kind {
            RawDeviceKind::Can => {
                let s = &d.sim;
                let sim_keys = [
                    s.scenario.is_some(),
                    s.counts_per_rev.is_some(),
                    s.substeps.is_some(),
                    s.quantization.is_some(),
                    s.transport_delay.is_some(),
                    s.torque_saturation.is_some(),
                ];
                if sim_keys.iter().any(|&k| k) {
                    return Err(self.map.error(
                        "device.sim",
                        "[device.sim] keys are given but kind = \"can\"; remove them (the walls are [[wall]]) or set \
                         kind = \"sim\"",
                    ));
                }
                let Some(raw) = &d.can else {
                    return Err(self.map.error(
                        "device.kind",
                        "\"can\" needs a [device.can] table (interface, bus, ids, field widths, six \
                         [[device.can.axis]]; see config/can-classic.toml and docs/can-protocol.md)",
                    ));
                };
                if (raw.period_s - control_period_s).abs() > 1e-12 {
                    return Err(self.map.error(
                        "device.can.period_s",
                        format!(
                            "{} s differs from [control] period_s = {} s: the bus runs one cycle per control period; \
                             set both to the same value",
                            num(raw.period_s),
                            num(control_period_s)
                        ),
                    ));
                }
                let can = crate::can::lower_can(self.map, raw)?;
                self.torques_on_the_wire(&can, torque_nm_max)?;
                Ok(DeviceSettings::Can(Box::new(can)))
            }
            RawDeviceKind::Sim => {
                if d.can.is_some() {
                    return Err(self.map.error(
                        "device.can",
                        "[device.can] is given but kind = \"sim\"; remove the table or set kind = \"can\"",
                    ));
                }
                let s = &d.sim;
                let counts_per_rev = match s.counts_per_rev {
                    None => None,
                    Some(c) => Some(self.num(
                        Some(c),
                        "device.sim.counts_per_rev",
                        "> 0 (counts per revolution)",
                        |x| x > 0.0,
                        0.0,
                    )?),
                };
                let substeps = match s.substeps {
                    None => None,
                    Some(n) => Some(self.int(Some(n), "device.sim.substeps", 1, 1000, 0)? as u32),
                };
                Ok(DeviceSettings::Sim(SimDeviceSettings {
                    scenario: s.scenario.as_ref().map(|p| {
                        let p = PathBuf::from(p);
                        if p.is_absolute() { p } else { folder.join(p) }
                    }),
                    counts_per_rev,
                    substeps,
                    quantization: s.quantization,
                    transport_delay: s.transport_delay,
                    torque_saturation: s.torque_saturation,
                }))
            }
        }
    }

    /// The walls, each one `tau_haptics::Wall::new` accepts at `home_m + point_offset_m` (so that the daemon's
    /// set-up cannot fail on one without a line and a key): a finite point, a normal of length 1e-9 ..= 1e150.
    fn walls(&self, walls: &[RawWall], home_m: [f64; 3]) -> Result<Vec<WallSettings>> {
        walls
            .iter()
            .enumerate()
            .map(|(i, w)| {
                let at = |k: &str| format!("wall[{}].{k}", i + 1);
                if !(0..3).all(|k| w.point_offset_m[k].is_finite() && (home_m[k] + w.point_offset_m[k]).is_finite()) {
                    return Err(self.map.error(
                        &at("point_offset_m"),
                        "all three components must be finite numbers (an offset from the operating point, m)",
                    ));
                }
                // Scaled by the largest component, so that neither [1e200, 0, 0] nor [1e-200, 0, 0] over- or
                // underflows (the command server computes it alike).
                let scale = w.normal.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
                if !(w.normal.iter().all(|x| x.is_finite()) && scale > 0.0) {
                    return Err(self.map.error(
                        &at("normal"),
                        "must be a finite, non-zero vector (the outward normal, pointing into free space)",
                    ));
                }
                let length = scale * w.normal.iter().map(|x| (x / scale).powi(2)).sum::<f64>().sqrt();
                if !(WALL_NORMAL_LENGTH_MIN..=WALL_NORMAL_LENGTH_MAX).contains(&length) {
                    let what =
                        if length < WALL_NORMAL_LENGTH_MIN { "too short to give a direction" } else { "too long" };
                    return Err(self.map.error(
                        &at("normal"),
                        format!(
                            "its length {} is {what}; give a length between {} and {} (any length in between will \
                             do: it is normalised)",
                            num(length),
                            num(WALL_NORMAL_LENGTH_MIN),
                            num(WALL_NORMAL_LENGTH_MAX)
                        ),
                    ));
                }
                // The tool starts at the operating point (offset 0): never inside a wall.
                let depth_m = depth_inside_wall_m([0.0; 3], w.point_offset_m, w.normal);
                if depth_m > 0.0 {
                    return Err(self.map.error(
                        &at("point_offset_m"),
                        format!(
                            "the operating point (geometry.home.tcp_position_m, where the tool starts) is {} mm \
                             inside this wall: {START_INSIDE_WALL_FIX}",
                            num_mm(depth_m)
                        ),
                    ));
                }
                Ok(WallSettings { point_offset_m: w.point_offset_m, normal: w.normal })
            })
            .collect()
    }
}

/// Validates the daemon's sections; relative paths are resolved against `folder`.
pub(crate) fn lower(
    map: &SourceMap<'_>,
    raw: &crate::raw::RawConfig,
    folder: &std::path::Path,
) -> Result<DaemonSettings> {
    let l = Lower { map };
    Ok(DaemonSettings {
        rt: l.rt(&raw.rt)?,
        safety: l.safety(&raw.safety)?,
        device: l.device(&raw.device, folder, raw.control.period_s, &raw.limits.torque_nm_max)?,
        walls: l.walls(&raw.wall, raw.geometry.home.tcp_position_m)?,
        ipc: crate::ipc::lower(map, &raw.ipc)?,
    })
}
