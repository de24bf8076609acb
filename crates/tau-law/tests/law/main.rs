//! Integration tests of the runtime control law: one binary, one module per feature, shared helpers in
//! `support`.
//!
//! Not here: the offline design (`tau-control`'s tests) and the contact reference (`tau-haptics`' tests).

mod anti_windup;
mod clamp;
mod closed_loop;
mod faults;
mod observer;
mod projection;
mod support;
mod transfer;
