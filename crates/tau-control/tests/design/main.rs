//! Integration tests of the offline design math: one binary, one module per feature, shared helpers in
//! `support`.
//!
//! Not here: tests of the runtime control law or of the loop; those live with the loop-facing code.

mod coordinates;
mod dare;
mod delay;
mod inputs;
mod lqi;
mod support;
mod weights;
mod zoh;
