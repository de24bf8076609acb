//! The command channel's payloads and their validation. A client sends a [`CommandRequest`] (fixed-size,
//! `#[repr(C)]`); the daemon's server checks it against [`CommandLimits`] and the walls it knows of
//! ([`Validator`]) and either hands the resulting [`Command`] to the loop or answers with a
//! [`CommandResponse`] whose message names the field and the allowed range. A rejected request changes nothing.
//!
//! Not here: the iceoryx2 service and the server thread (`server.rs`), applying a command in the loop
//! (`taud`'s `bridge.rs` and the daemon).
#![allow(unsafe_code)] // The `ZeroCopySend` derive emits `unsafe impl`; the payloads are plain numbers.

use std::fmt;

use iceoryx2::prelude::ZeroCopySend;

/// Layout version of [`CommandRequest`] and [`CommandResponse`].
pub const COMMAND_VERSION: u32 = 1;
/// Bytes of text in a [`CommandResponse`] message.
pub const MESSAGE_BYTES: usize = 240;
/// Shortest wall normal accepted (it is normalised; any longer length will do). The same bound as the
/// configuration file's `[[wall]] normal` (`tau-config`) and `tau_haptics::Wall::new`.
pub const NORMAL_LENGTH_MIN: f64 = 1e-9;
/// Longest wall normal accepted, as in the configuration file: a longer one's squared length comes near the
/// largest `f64` (1.8e308), and a normal of length 1e200 computed naively overflows to `inf` and normalises to
/// zero (the cycle would then refuse the command after the server had counted it). Any length in between will
/// do: the normal is normalised.
pub const NORMAL_LENGTH_MAX: f64 = 1e150;

/// [`CommandRequest::kind`] codes.
pub mod kind {
    /// Move wall `index` to (`point_m`, `normal`).
    pub const MOVE_WALL: u32 = 1;
    /// Add a wall (`point_m`, `normal`) at the end of the list.
    pub const ADD_WALL: u32 = 2;
    /// Remove wall `index` (later walls move down by one).
    pub const REMOVE_WALL: u32 = 3;
    /// Set the stiffness scale (`value`).
    pub const SET_STIFFNESS: u32 = 4;
    /// Enable (`enabled` = 1) or disable (0) the torque output.
    pub const SET_OUTPUT: u32 = 5;
    /// Clear a latched fault.
    pub const CLEAR_FAULT: u32 = 6;
    /// Names, by code − 1.
    pub const NAMES: [&str; 6] = ["move-wall", "add-wall", "remove-wall", "set-stiffness", "set-output", "clear-fault"];
}

/// A request as it travels: plain numbers, interpreted by `kind`; unused fields are ignored.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, ZeroCopySend)]
#[type_name("tau::CommandRequest.v1")]
pub struct CommandRequest {
    /// [`COMMAND_VERSION`].
    pub version: u32,
    /// One of [`kind`].
    pub kind: u32,
    /// Wall index (move, remove).
    pub index: u32,
    /// 1 enable, 0 disable (set-output).
    pub enabled: u32,
    /// A point on the wall's surface, world frame (m) (move, add).
    pub point_m: [f64; 3],
    /// Outward normal, any length ≥ [`NORMAL_LENGTH_MIN`] (move, add).
    pub normal: [f64; 3],
    /// Stiffness scale, a fraction of the designed position stiffness (set-stiffness).
    pub value: f64,
}

/// [`CommandResponse::status`] codes.
pub mod status {
    /// Validated and queued for the loop's next cycle boundary.
    pub const ACCEPTED: u32 = 0;
    /// Invalid; nothing changed. The message names the field and the allowed range.
    pub const REJECTED: u32 = 1;
    /// Valid but the loop's queue was full; nothing changed, try again.
    pub const BUSY: u32 = 2;
}

/// The answer to one request.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("tau::CommandResponse.v1")]
pub struct CommandResponse {
    /// [`COMMAND_VERSION`].
    pub version: u32,
    /// One of [`status`].
    pub status: u32,
    /// Commands accepted by the server since it started (this one included if accepted).
    pub accepted: u64,
    /// Walls after this request.
    pub walls: u32,
    /// Bytes used in `message`.
    pub message_len: u32,
    /// UTF-8 text: empty when accepted, else the reason.
    pub message: [u8; MESSAGE_BYTES],
}

impl CommandResponse {
    /// A response with `status` and the text `message` (cut at [`MESSAGE_BYTES`] on a character boundary).
    pub fn new(status: u32, accepted: u64, walls: usize, message: &str) -> CommandResponse {
        let mut text = [0u8; MESSAGE_BYTES];
        let mut len = message.len().min(MESSAGE_BYTES);
        while !message.is_char_boundary(len) {
            len -= 1;
        }
        text[..len].copy_from_slice(&message.as_bytes()[..len]);
        CommandResponse {
            version: COMMAND_VERSION,
            status,
            accepted,
            walls: u32::try_from(walls).unwrap_or(u32::MAX),
            message_len: len as u32,
            message: text,
        }
    }

    /// The message text.
    pub fn message(&self) -> &str {
        let len = (self.message_len as usize).min(MESSAGE_BYTES);
        std::str::from_utf8(&self.message[..len]).unwrap_or("(message is not UTF-8)")
    }
}

/// A wall as a command carries it (validated: finite, normal not zero, point inside the allowed box).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallSpec {
    /// A point on the surface (m).
    pub point_m: [f64; 3],
    /// The outward unit normal.
    pub normal: [f64; 3],
}

/// A validated command, ready to be applied at a cycle boundary.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Command {
    /// Replace wall `index`.
    MoveWall {
        /// Which wall (0-based).
        index: usize,
        /// Its new place.
        wall: WallSpec,
    },
    /// Append a wall.
    AddWall(WallSpec),
    /// Remove wall `index`; the walls after it move down by one.
    RemoveWall {
        /// Which wall (0-based).
        index: usize,
    },
    /// Scale the position stiffness of the controller (fraction of the designed gains).
    SetStiffnessScale(f64),
    /// Enable (true) or disable the torque output.
    SetOutput(bool),
    /// Clear a latched fault (the loop honours it only with a still device).
    ClearFault,
}

/// What the configuration allows; built by the daemon from its validated configuration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CommandLimits {
    /// Most walls at once.
    pub walls_max: usize,
    /// Lower corner of the box a wall's point must lie in (m), usually the workspace box.
    pub wall_point_m_min: [f64; 3],
    /// Upper corner of that box (m).
    pub wall_point_m_max: [f64; 3],
    /// Smallest stiffness scale.
    pub stiffness_scale_min: f64,
    /// Largest stiffness scale.
    pub stiffness_scale_max: f64,
}

/// Why a request was rejected. `Display` names the field and the allowed range.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum CommandError {
    /// Another layout version.
    #[error("version: {given} is not supported (allowed: {COMMAND_VERSION})")]
    Version {
        /// What the request said.
        given: u32,
    },
    /// No such command.
    #[error(
        "kind: {given} is not a command (allowed: 1 move-wall, 2 add-wall, 3 remove-wall, 4 set-stiffness, 5 set-output, 6 clear-fault)"
    )]
    Kind {
        /// What the request said.
        given: u32,
    },
    /// A wall index that does not exist.
    #[error("index: {given} is not a wall (allowed: {})", index_range(*.count))]
    WallIndex {
        /// What the request said.
        given: u32,
        /// Walls there are.
        count: usize,
    },
    /// No room for another wall.
    #[error("walls: already {max} walls (allowed: at most {max}; remove one first)")]
    TooManyWalls {
        /// The limit.
        max: usize,
    },
    /// A NaN or infinite number.
    #[error("{field}[{axis}]: {} is not a finite number (allowed: finite)", num(*.value))]
    NonFinite {
        /// Which field.
        field: &'static str,
        /// Which component.
        axis: usize,
        /// What the request said.
        value: f64,
    },
    /// A wall point outside the allowed box.
    #[error("point_m[{axis}]: {} m is outside the workspace (allowed: {} ..= {} m)", num(*.value), num(*.min), num(*.max))]
    WallPoint {
        /// Which component.
        axis: usize,
        /// What the request said (m).
        value: f64,
        /// Lower bound (m).
        min: f64,
        /// Upper bound (m).
        max: f64,
    },
    /// A zero (or nearly zero) normal.
    #[error(
        "normal: length {} has no direction (allowed: length {} ..= {}; it is normalised)",
        num(*.length), num(NORMAL_LENGTH_MIN), num(NORMAL_LENGTH_MAX)
    )]
    ZeroNormal {
        /// Its length.
        length: f64,
    },
    /// A normal so long that its length is near the float range.
    #[error(
        "normal: length {} is too long (allowed: length {} ..= {}; it is normalised, so a shorter vector of the same \
         direction will do)",
        num(*.length), num(NORMAL_LENGTH_MIN), num(NORMAL_LENGTH_MAX)
    )]
    LongNormal {
        /// Its length (computed without overflow).
        length: f64,
    },
    /// A stiffness scale out of range.
    #[error("value (stiffness scale): {} is out of range (allowed: {} ..= {})", num(*.value), num(*.min), num(*.max))]
    StiffnessScale {
        /// What the request said.
        value: f64,
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
    },
    /// An `enabled` flag other than 0 or 1.
    #[error("enabled: {given} is not a flag (allowed: 0 disable, 1 enable)")]
    Enabled {
        /// What the request said.
        given: u32,
    },
}

/// A number as messages print it: plain for everyday magnitudes, in exponent form from 1e6 up and below 1e-4
/// (`{}` writes 1e308 as 309 digits, which would cut the response's message before the allowed range). The same
/// rule as `tau_config::num`, which this layer-0 crate cannot depend on.
fn num(x: f64) -> String {
    let a = x.abs();
    if x.is_finite() && a != 0.0 && !(1e-4..1e6).contains(&a) { format!("{x:e}") } else { format!("{x}") }
}

/// The Euclidean length of `v` without overflow or underflow: scaled by its largest component first (a naive
/// `sqrt(x² + y² + z²)` is `inf` for `[1e200, 0, 0]` and 0 for `[1e-200, 0, 0]`).
fn length(v: &[f64; 3]) -> f64 {
    let scale = v.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    if scale == 0.0 { 0.0 } else { scale * v.iter().map(|x| (x / scale).powi(2)).sum::<f64>().sqrt() }
}

fn index_range(count: usize) -> String {
    if count == 0 { "none, there are no walls".to_string() } else { format!("0 ..= {}", count - 1) }
}

/// Validates requests against the limits and the present wall count, which it tracks as commands are
/// accepted (the loop applies every accepted command, in order).
#[derive(Clone, Debug)]
pub struct Validator {
    limits: CommandLimits,
    walls: usize,
}

impl Validator {
    /// A validator for a loop that starts with `walls` walls.
    pub fn new(limits: CommandLimits, walls: usize) -> Validator {
        Validator { limits, walls }
    }

    /// Walls there are (after the accepted commands).
    pub fn walls(&self) -> usize {
        self.walls
    }

    /// The limits.
    pub fn limits(&self) -> &CommandLimits {
        &self.limits
    }

    /// Checks `req` without changing anything.
    ///
    /// # Errors
    /// The first field found out of its range.
    pub fn check(&self, req: &CommandRequest) -> Result<Command, CommandError> {
        if req.version != COMMAND_VERSION {
            return Err(CommandError::Version { given: req.version });
        }
        match req.kind {
            kind::MOVE_WALL => {
                let index = self.index(req.index)?;
                Ok(Command::MoveWall { index, wall: self.wall(req)? })
            }
            kind::ADD_WALL => {
                if self.walls >= self.limits.walls_max {
                    return Err(CommandError::TooManyWalls { max: self.limits.walls_max });
                }
                Ok(Command::AddWall(self.wall(req)?))
            }
            kind::REMOVE_WALL => Ok(Command::RemoveWall { index: self.index(req.index)? }),
            kind::SET_STIFFNESS => {
                let (min, max) = (self.limits.stiffness_scale_min, self.limits.stiffness_scale_max);
                if !(req.value >= min && req.value <= max) {
                    return Err(CommandError::StiffnessScale { value: req.value, min, max });
                }
                Ok(Command::SetStiffnessScale(req.value))
            }
            kind::SET_OUTPUT => match req.enabled {
                0 => Ok(Command::SetOutput(false)),
                1 => Ok(Command::SetOutput(true)),
                given => Err(CommandError::Enabled { given }),
            },
            kind::CLEAR_FAULT => Ok(Command::ClearFault),
            given => Err(CommandError::Kind { given }),
        }
    }

    /// Records that `cmd` was handed to the loop (keeps the wall count in step).
    pub fn accepted(&mut self, cmd: &Command) {
        match cmd {
            Command::AddWall(_) => self.walls += 1,
            Command::RemoveWall { .. } => self.walls -= 1,
            _ => {}
        }
    }

    fn index(&self, given: u32) -> Result<usize, CommandError> {
        let index = given as usize;
        if index < self.walls { Ok(index) } else { Err(CommandError::WallIndex { given, count: self.walls }) }
    }

    fn wall(&self, req: &CommandRequest) -> Result<WallSpec, CommandError> {
        for (field, v) in [("point_m", &req.point_m), ("normal", &req.normal)] {
            if let Some(axis) = v.iter().position(|x| !x.is_finite()) {
                return Err(CommandError::NonFinite { field, axis, value: v[axis] });
            }
        }
        for axis in 0..3 {
            let (value, min, max) =
                (req.point_m[axis], self.limits.wall_point_m_min[axis], self.limits.wall_point_m_max[axis]);
            if !(value >= min && value <= max) {
                return Err(CommandError::WallPoint { axis, value, min, max });
            }
        }
        let length = length(&req.normal);
        if !(length >= NORMAL_LENGTH_MIN) {
            return Err(CommandError::ZeroNormal { length });
        }
        if length > NORMAL_LENGTH_MAX {
            return Err(CommandError::LongNormal { length });
        }
        Ok(WallSpec { point_m: req.point_m, normal: req.normal.map(|x| x / length) })
    }
}

impl CommandRequest {
    fn with(kind: u32) -> CommandRequest {
        CommandRequest { version: COMMAND_VERSION, kind, ..CommandRequest::default() }
    }

    /// Move wall `index`.
    pub fn move_wall(index: u32, point_m: [f64; 3], normal: [f64; 3]) -> CommandRequest {
        CommandRequest { index, point_m, normal, ..CommandRequest::with(kind::MOVE_WALL) }
    }

    /// Add a wall.
    pub fn add_wall(point_m: [f64; 3], normal: [f64; 3]) -> CommandRequest {
        CommandRequest { point_m, normal, ..CommandRequest::with(kind::ADD_WALL) }
    }

    /// Remove wall `index`.
    pub fn remove_wall(index: u32) -> CommandRequest {
        CommandRequest { index, ..CommandRequest::with(kind::REMOVE_WALL) }
    }

    /// Set the stiffness scale.
    pub fn set_stiffness(scale: f64) -> CommandRequest {
        CommandRequest { value: scale, ..CommandRequest::with(kind::SET_STIFFNESS) }
    }

    /// Enable or disable the output.
    pub fn set_output(enabled: bool) -> CommandRequest {
        CommandRequest { enabled: u32::from(enabled), ..CommandRequest::with(kind::SET_OUTPUT) }
    }

    /// Clear a fault.
    pub fn clear_fault() -> CommandRequest {
        CommandRequest::with(kind::CLEAR_FAULT)
    }
}

impl fmt::Display for Command {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Command::MoveWall { index, wall } => {
                write!(f, "move wall {index} to point {:?} m, normal {:?}", wall.point_m, wall.normal)
            }
            Command::AddWall(wall) => write!(f, "add a wall at point {:?} m, normal {:?}", wall.point_m, wall.normal),
            Command::RemoveWall { index } => write!(f, "remove wall {index}"),
            Command::SetStiffnessScale(s) => write!(f, "set the stiffness scale to {s}"),
            Command::SetOutput(true) => f.write_str("enable the output"),
            Command::SetOutput(false) => f.write_str("disable the output"),
            Command::ClearFault => f.write_str("clear the fault"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn validator() -> Validator {
        let limits = CommandLimits {
            walls_max: 4,
            wall_point_m_min: [0.1, -0.05, -0.05],
            wall_point_m_max: [0.2, 0.05, 0.05],
            stiffness_scale_min: 0.1,
            stiffness_scale_max: 1.0,
        };
        Validator::new(limits, 1)
    }

    const POINT: [f64; 3] = [0.15, 0.0, 0.0];

    fn refused(req: CommandRequest) -> String {
        validator().check(&req).expect_err("refused").to_string()
    }

    #[test]
    fn a_huge_normal_is_refused_by_the_server_not_normalised_to_zero() {
        for req in [
            CommandRequest::add_wall(POINT, [1e200, 0.0, 0.0]),
            CommandRequest::move_wall(0, POINT, [0.0, -1e300, 1e300]),
        ] {
            let shown = refused(req);
            assert!(shown.starts_with("normal: length 1"), "{shown}");
            assert!(shown.contains("is too long (allowed: length 1e-9 ..= 1e150; it is normalised"), "{shown}");
        }
        let shown = refused(CommandRequest::add_wall(POINT, [1e200, 0.0, 0.0]));
        assert_eq!(
            shown,
            "normal: length 1e200 is too long (allowed: length 1e-9 ..= 1e150; it is normalised, so a shorter vector \
             of the same direction will do)"
        );
    }

    #[test]
    fn normals_at_the_bounds_are_normalised_exactly() {
        let v = validator();
        for (normal, unit) in [
            ([1e150, 0.0, 0.0], [1.0, 0.0, 0.0]),
            ([0.0, 3e149, 4e149], [0.0, 0.6, 0.8]),
            ([0.0, 0.0, -2e-9], [0.0, 0.0, -1.0]),
            ([3e-9, 4e-9, 0.0], [0.6, 0.8, 0.0]),
        ] {
            let Ok(Command::AddWall(wall)) = v.check(&CommandRequest::add_wall(POINT, normal)) else {
                panic!("{normal:?} is accepted")
            };
            let off = wall.normal.iter().zip(unit).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
            assert!(off < 1e-15, "{normal:?} → {:?}", wall.normal);
        }
        // Below the shortest length: no direction (a naive length underflows to 0 for 1e-200 as well).
        assert_eq!(
            refused(CommandRequest::add_wall(POINT, [1e-200, 0.0, 0.0])),
            "normal: length 1e-200 has no direction (allowed: length 1e-9 ..= 1e150; it is normalised)"
        );
    }

    #[test]
    fn numbers_in_messages_are_readable() {
        let shown = refused(CommandRequest::add_wall([1e308, 0.0, 0.0], [1.0, 0.0, 0.0]));
        assert_eq!(shown, "point_m[0]: 1e308 m is outside the workspace (allowed: 0.1 ..= 0.2 m)");
        assert!(shown.len() < MESSAGE_BYTES, "the whole message fits the response");
        assert_eq!(
            refused(CommandRequest::set_stiffness(1e300)),
            "value (stiffness scale): 1e300 is out of range (allowed: 0.1 ..= 1)"
        );
    }
}
