//! Integration tests of the virtual environment and its rendering: one binary, one module per feature, shared
//! helpers in `support`.
//!
//! Not here: the zero-allocation proof (`tests/no_alloc.rs`, its own binary because it installs a global
//! allocator) and the control law's own tests (`tau-law`).

#[path = "../common/mod.rs"]
mod common;

mod collision;
mod contact;
mod projection;
mod render;
mod support;
