//! The command channel over the real command socket in this process: every command is accepted and reaches the
//! sink in order; every kind of bad request is rejected with a message naming the field and the allowed range,
//! and changes nothing (the sink gets nothing, the wall count stays).

use std::sync::{Arc, Mutex};
use std::time::Duration;

use tau_ipc::command::{COMMAND_VERSION, CommandRequest, kind, status};
use tau_ipc::{Command, CommandClient, CommandLimits, CommandSink, ServiceNames, WallSpec, server};

#[derive(Clone, Default)]
struct Recorder(Arc<Mutex<Vec<Command>>>, Arc<Mutex<usize>>);

impl CommandSink for Recorder {
    fn push(&mut self, cmd: Command) -> bool {
        let mut v = self.0.lock().unwrap();
        if v.len() >= *self.1.lock().unwrap() {
            return false;
        }
        v.push(cmd);
        true
    }
}

const LIMITS: CommandLimits = CommandLimits {
    walls_max: 3,
    wall_point_m_min: [-0.1, -0.1, 0.0],
    wall_point_m_max: [0.1, 0.1, 0.3],
    stiffness_scale_min: 0.1,
    stiffness_scale_max: 1.0,
};

fn names(test: &str) -> ServiceNames {
    ServiceNames::new(&format!("tau-test-{}-{test}", std::process::id())).unwrap()
}

struct Rig {
    client: CommandClient,
    sink: Recorder,
    _server: tau_ipc::ServerHandle,
}

impl Rig {
    fn new(test: &str, walls: usize, room: usize) -> Rig {
        let names = names(test);
        let sink = Recorder::default();
        *sink.1.lock().unwrap() = room;
        let server = server::spawn(sink.clone(), tau_ipc::ServerSettings::new(names.clone(), LIMITS, walls)).unwrap();
        let client = CommandClient::new(names, &format!("client-{test}")).unwrap();
        Rig { client, sink, _server: server }
    }

    fn send(&mut self, req: CommandRequest) -> tau_ipc::CommandResponse {
        self.client.send(req, Duration::from_secs(5)).unwrap()
    }

    fn received(&self) -> Vec<Command> {
        self.sink.0.lock().unwrap().clone()
    }
}

#[test]
fn every_command_is_accepted_and_reaches_the_loop_in_order() {
    let mut rig = Rig::new("accept", 1, 100);
    let wall = WallSpec { point_m: [0.0, 0.0, 0.1], normal: [0.0, 0.0, 1.0] };
    let cases = [
        (CommandRequest::move_wall(0, [0.0, 0.0, 0.1], [0.0, 0.0, 2.0]), Command::MoveWall { index: 0, wall }),
        (CommandRequest::add_wall([0.0, 0.0, 0.1], [0.0, 0.0, 0.5]), Command::AddWall(wall)),
        (CommandRequest::remove_wall(1), Command::RemoveWall { index: 1 }),
        (CommandRequest::set_stiffness(0.5), Command::SetStiffnessScale(0.5)),
        (CommandRequest::set_stiffness(1.0), Command::SetStiffnessScale(1.0)),
        (CommandRequest::set_output(false), Command::SetOutput(false)),
        (CommandRequest::set_output(true), Command::SetOutput(true)),
        (CommandRequest::clear_fault(), Command::ClearFault),
    ];
    let walls_after = [1, 2, 1, 1, 1, 1, 1, 1];
    for (i, (req, _)) in cases.iter().enumerate() {
        let r = rig.send(*req);
        assert_eq!((r.status, r.message()), (status::ACCEPTED, ""), "{req:?}");
        assert_eq!(r.accepted, i as u64 + 1);
        assert_eq!(r.walls as usize, walls_after[i]);
    }
    assert_eq!(rig.received(), cases.map(|(_, c)| c).to_vec(), "normals are normalised, order is kept");
}

#[test]
fn each_kind_of_bad_request_is_rejected_with_its_message_and_changes_nothing() {
    let mut rig = Rig::new("reject", 2, 100);
    let ok = [0.0, 0.0, 0.1];
    let up = [0.0, 0.0, 1.0];
    let cases: Vec<(CommandRequest, &str)> = vec![
        (CommandRequest { version: 2, ..CommandRequest::clear_fault() }, "version: 2 is not supported (allowed: 1)"),
        (
            CommandRequest { version: COMMAND_VERSION, kind: 9, ..Default::default() },
            "kind: 9 is not a command (allowed: 1 move-wall, 2 add-wall, 3 remove-wall, 4 set-stiffness, 5 set-output, 6 clear-fault)",
        ),
        (CommandRequest { version: COMMAND_VERSION, kind: 0, ..Default::default() }, "kind: 0 is not a command"),
        (CommandRequest::move_wall(2, ok, up), "index: 2 is not a wall (allowed: 0 ..= 1)"),
        (CommandRequest::remove_wall(7), "index: 7 is not a wall (allowed: 0 ..= 1)"),
        (
            CommandRequest::add_wall([0.0, 0.5, 0.1], up),
            "point_m[1]: 0.5 m is outside the workspace (allowed: -0.1 ..= 0.1 m)",
        ),
        (
            CommandRequest::move_wall(0, [0.0, 0.0, -0.01], up),
            "point_m[2]: -0.01 m is outside the workspace (allowed: 0 ..= 0.3 m)",
        ),
        (
            CommandRequest::add_wall([f64::NAN, 0.0, 0.1], up),
            "point_m[0]: NaN is not a finite number (allowed: finite)",
        ),
        (
            CommandRequest::move_wall(1, ok, [0.0, f64::INFINITY, 0.0]),
            "normal[1]: inf is not a finite number (allowed: finite)",
        ),
        (
            CommandRequest::add_wall(ok, [0.0, 0.0, 0.0]),
            "normal: length 0 has no direction (allowed: length 1e-9 ..= 1e150; it is normalised)",
        ),
        (CommandRequest::set_stiffness(1.5), "value (stiffness scale): 1.5 is out of range (allowed: 0.1 ..= 1)"),
        (CommandRequest::set_stiffness(0.05), "value (stiffness scale): 0.05 is out of range (allowed: 0.1 ..= 1)"),
        (CommandRequest::set_stiffness(f64::NAN), "value (stiffness scale): NaN is out of range (allowed: 0.1 ..= 1)"),
        (
            CommandRequest { enabled: 2, ..CommandRequest::set_output(true) },
            "enabled: 2 is not a flag (allowed: 0 disable, 1 enable)",
        ),
    ];
    for (req, message) in &cases {
        let r = rig.send(*req);
        assert_eq!(r.status, status::REJECTED, "{req:?}");
        assert!(r.message().starts_with(message), "{req:?}: got {:?}, expected {message:?}", r.message());
        assert_eq!((r.accepted, r.walls), (0, 2), "a rejected request changes nothing");
    }
    assert!(rig.received().is_empty(), "nothing reached the loop");
    assert_eq!(kind::NAMES.len(), 6);
}

#[test]
fn too_many_walls_and_a_full_queue_are_refused_without_changes() {
    let mut rig = Rig::new("full", 3, 1);
    let r = rig.send(CommandRequest::add_wall([0.0, 0.0, 0.1], [0.0, 0.0, 1.0]));
    assert_eq!(
        (r.status, r.message()),
        (status::REJECTED, "walls: already 3 walls (allowed: at most 3; remove one first)")
    );
    assert_eq!(rig.send(CommandRequest::remove_wall(0)).status, status::ACCEPTED);
    // The queue (room 1) is now full: valid, but busy; the wall count is not touched.
    let r = rig.send(CommandRequest::remove_wall(0));
    assert_eq!((r.status, r.walls, r.accepted), (status::BUSY, 2, 1));
    assert!(r.message().contains("queue is full"));
    assert_eq!(rig.received(), vec![Command::RemoveWall { index: 0 }]);
}

#[test]
fn without_a_daemon_the_client_says_so() {
    let mut client = CommandClient::new(names("absent"), "client-absent").unwrap();
    let e = client.send(CommandRequest::clear_fault(), Duration::from_millis(100)).unwrap_err();
    assert!(e.to_string().starts_with("no daemon: nothing answers the command socket"), "{e}");
}

/// Who may command: the daemon's user and root always, a group's members only when the group is configured
/// (by primary group here; supplementary groups come from the group database, tested with real users in
/// taud's multi-user test).
#[test]
fn only_the_daemons_user_root_and_the_configured_group_may_command() {
    let own = tau_ipc::CommandAccess { uid: 5000, user: "taud".into(), group: None };
    assert_eq!(own.check(5000, 5000), Ok(()));
    assert_eq!(own.check(0, 0), Ok(()));
    let e = own.check(5001, 5001).unwrap_err();
    assert!(
        e.starts_with("not allowed:") && e.contains("only the daemon's user taud") && e.contains("command_group"),
        "{e}"
    );
    let grp = tau_ipc::CommandAccess { group: Some(("haptics".into(), 4242)), ..own };
    assert_eq!(grp.check(5001, 4242), Ok(()));
    let e = grp.check(5001, 5001).unwrap_err();
    assert!(e.contains("nor in group haptics") && e.contains("usermod -aG haptics"), "{e}");
    let e = tau_ipc::CommandAccess::with_group("tau-no-such-group-xyz").unwrap_err();
    assert!(e.contains("no such group") && e.contains("groupadd"), "{e}");
}

/// A stream of requests in one write, and a request cut in two writes, are answered one by one.
#[test]
fn requests_split_or_joined_on_the_socket_are_answered_each() {
    use std::io::{Read, Write};
    let rig = Rig::new("split", 1, 100);
    let path = tau_ipc::IpcRoot::get().command_socket(&format!("tau-test-{}-split", std::process::id()));
    let mut s = std::os::unix::net::UnixStream::connect(&path).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let a = CommandRequest::set_stiffness(0.5);
    let b = CommandRequest::set_stiffness(2.0);
    let mut two = tau_ipc::wire::bytes(&a).to_vec();
    two.extend_from_slice(tau_ipc::wire::bytes(&b));
    s.write_all(&two[..100]).unwrap();
    std::thread::sleep(Duration::from_millis(20));
    s.write_all(&two[100..]).unwrap();
    let mut buf = [0u8; 264];
    s.read_exact(&mut buf).unwrap();
    let r1: tau_ipc::CommandResponse = tau_ipc::wire::from_bytes(&buf).unwrap();
    s.read_exact(&mut buf).unwrap();
    let r2: tau_ipc::CommandResponse = tau_ipc::wire::from_bytes(&buf).unwrap();
    assert_eq!((r1.status, r2.status), (status::ACCEPTED, status::REJECTED), "{}", r2.message());
    assert_eq!(rig.received(), vec![Command::SetStiffnessScale(0.5)]);
}
