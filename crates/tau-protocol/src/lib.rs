//! The TAU's CAN protocol as pure data: the frame plan built from `[device.can]` ([`Plan`]), encoding and decoding
//! of SYNC, encoder and torque frames with rolling counters ([`Plan::decode`] never panics: every byte pattern is
//! a [`Message`] or a [`DecodeError`]), the assembly of one encoder sample from a cycle's frames
//! ([`SampleAssembler`]), the worst-case bus load with stuff bits ([`BusLoad`]), and the DBC file ([`dbc::dbc`]).
//! `docs/can-protocol.md` describes the frames and the decisions behind them.
//!
//! Not here: sockets, files or clocks (`tau-can` opens sockets, `tau-config` reads files); what the loop does with
//! a stale sample (`tau-loop`).

mod bits;
mod busload;
pub mod config;
mod counter;
pub mod dbc;
mod plan;

pub use busload::{BusLoad, FrameLoad, classic_frame_bits, fd_frame_bits};
pub use config::{CanSettings, KeyError, RawCan, validate};
pub use counter::{Assembly, CounterStep, SampleAssembler, classify};
pub use plan::{
    AXES, AxisScaling, BusKind, COUNTER_BITS_MAX, COUNTER_BITS_MIN, DecodeError, Direction, FD_LENGTHS, FRAMES_MAX,
    Fields, Frame, FrameLayout, Message, Plan, PlanError, PlanSpec, STANDARD_ID_MAX, SYNC_LEN, SaturationMask,
    fd_length,
};
