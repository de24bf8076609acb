//! The loop's side of the command queue (`taud::bridge`) allocates nothing: thousands of cycles taking commands,
//! after warm-up (counted by the test binary's allocator, `alloc.rs`).
//!
//! Not here: the daemon's own zero-allocation run (`alloc.rs`).

use tau_ipc::{Command, CommandSink, WallSpec};
use tau_loop::Commands;
use taud::bridge::command_queue;

#[test]
fn taking_commands_at_the_cycle_boundary_does_not_allocate() {
    let (mut tx, mut rx) = command_queue(64);
    let wall = WallSpec { point_m: [0.0, 0.0, 0.1], normal: [0.0, 0.0, 1.0] };
    let mut applied = 0usize;
    let ((), events) = tau_testkit::count_allocations(|| {
        for i in 0..10_000usize {
            if i % 3 == 0 {
                tx.push(Command::MoveWall { index: 0, wall });
                tx.push(Command::ClearFault);
            }
            let mut commands = Commands::default();
            rx.take(&mut commands, |_| applied += 1);
        }
    });
    assert_eq!(events, 0);
    assert_eq!(applied, 3334);
}
