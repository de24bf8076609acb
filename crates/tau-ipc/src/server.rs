//! The daemon's command server: a non-real-time thread that answers the command socket
//! (`<runtime folder>/<instance>.commands`, a Unix stream socket: one [`CommandRequest`] of 72 bytes in, one
//! [`CommandResponse`] of 264 bytes out, per request). Commands do not travel over shared memory: the kernel
//! tells the server who is calling (`SO_PEERCRED`), so a command is taken only from the daemon's own user,
//! root, and the members of the configured group ([`CommandAccess`]); anybody else gets a rejection that says
//! so, and the connection is closed. Each request is validated ([`Validator`]); an accepted command goes to a
//! [`CommandSink`] — in the daemon, a lock-free SPSC queue the loop empties at a cycle boundary — and a
//! rejected one gets a response naming the field and the allowed range, and changes nothing.
//!
//! Bounded: at most [`COMMAND_CLIENTS_MAX`] connections at once (more are answered "busy" and closed), a
//! request read without blocking, a response written with a short timeout (a client that does not read is
//! dropped).
//!
//! Not here: applying the command (the loop), the request layout (`command.rs`), where the socket is
//! (`root.rs`).

use std::io::{ErrorKind, Read, Write};
use std::os::unix::fs::{FileTypeExt, PermissionsExt};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::command::{Command, CommandLimits, CommandRequest, CommandResponse, Validator, status};
use crate::root::IpcRoot;
use crate::services::{COMMAND_CLIENTS_MAX, IpcError, ServiceNames};
use crate::wire;

/// Where accepted commands go.
pub trait CommandSink: Send + 'static {
    /// Hands `cmd` on; `false` if there is no room (the request is answered "busy" and not counted).
    fn push(&mut self, cmd: Command) -> bool;
}

/// Who may command: the daemon's user, root, and the members of one group.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CommandAccess {
    /// The daemon's user id.
    pub uid: u32,
    /// The daemon's user name (for messages).
    pub user: String,
    /// The group whose members may command too (`[ipc] command_group`): name and id.
    pub group: Option<(String, u32)>,
}

impl CommandAccess {
    /// This process's user only (and root).
    pub fn own_user() -> CommandAccess {
        let uid = nix::unistd::geteuid();
        let user = nix::unistd::User::from_uid(uid).ok().flatten().map_or_else(|| format!("uid {uid}"), |u| u.name);
        CommandAccess { uid: uid.as_raw(), user, group: None }
    }

    /// This process's user and the members of group `name`.
    ///
    /// # Errors
    /// The group does not exist (the message says how to create it).
    pub fn with_group(name: &str) -> Result<CommandAccess, String> {
        let mut a = CommandAccess::own_user();
        match nix::unistd::Group::from_name(name) {
            Ok(Some(g)) => {
                a.group = Some((name.to_string(), g.gid.as_raw()));
                Ok(a)
            }
            Ok(None) => Err(format!(
                "command_group {name:?}: no such group on this machine (create it: `groupadd {name}`, add users: \
                 `usermod -aG {name} USER`; or remove the key to accept commands from the daemon's user only)"
            )),
            Err(e) => Err(format!("command_group {name:?}: cannot read the group database: {e}")),
        }
    }

    /// Whether a peer of `uid` (primary group `gid`) may command; `Err` names why not.
    pub fn check(&self, uid: u32, gid: u32) -> Result<(), String> {
        if uid == self.uid || uid == 0 {
            return Ok(());
        }
        let who = nix::unistd::User::from_uid(nix::unistd::Uid::from_raw(uid)).ok().flatten();
        let name = who.as_ref().map_or_else(|| format!("uid {uid}"), |u| format!("{} (uid {uid})", u.name));
        if let Some((group, want)) = &self.group {
            let member = gid == *want
                || who.as_ref().is_some_and(|u| {
                    let c = std::ffi::CString::new(u.name.clone()).unwrap_or_default();
                    nix::unistd::getgrouplist(&c, nix::unistd::Gid::from_raw(gid))
                        .is_ok_and(|gs| gs.iter().any(|g| g.as_raw() == *want))
                });
            if member {
                return Ok(());
            }
            return Err(format!(
                "not allowed: {name} is neither the daemon's user {} nor in group {group} (`usermod -aG {group} \
                 USER` grants it)",
                self.user
            ));
        }
        Err(format!(
            "not allowed: only the daemon's user {} commands it (to grant a group: [ipc] command_group, \
             docs/ipc.md, Permissions)",
            self.user
        ))
    }
}

/// How the server runs.
#[derive(Clone, Debug)]
pub struct ServerSettings {
    /// Service names.
    pub names: ServiceNames,
    /// The socket (replaced if a socket is there: the caller holds the instance's lock).
    pub socket: PathBuf,
    /// Who may command.
    pub access: CommandAccess,
    /// Sleep between polls for connections and requests.
    pub poll: Duration,
    /// What requests may ask for.
    pub limits: CommandLimits,
    /// Walls the loop starts with.
    pub initial_walls: usize,
}

impl ServerSettings {
    /// Defaults for `names`: the socket in this process's runtime folder, this user only, poll 2 ms.
    pub fn new(names: ServiceNames, limits: CommandLimits, initial_walls: usize) -> ServerSettings {
        ServerSettings {
            socket: IpcRoot::get().command_socket(names.instance()),
            names,
            access: CommandAccess::own_user(),
            poll: Duration::from_millis(2),
            limits,
            initial_walls,
        }
    }
}

/// What the server did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ServerReport {
    /// Requests accepted and handed to the loop.
    pub accepted: u64,
    /// Requests rejected as invalid.
    pub rejected: u64,
    /// Valid requests refused because the queue was full.
    pub busy: u64,
    /// Connections refused: the peer may not command.
    pub refused_peers: u64,
}

/// The running server; dropping it stops the thread.
pub struct ServerHandle {
    stop: Arc<AtomicBool>,
    accepted: Arc<AtomicU64>,
    socket: PathBuf,
    thread: Option<JoinHandle<Result<ServerReport, IpcError>>>,
}

impl ServerHandle {
    /// Commands accepted so far.
    pub fn accepted(&self) -> u64 {
        self.accepted.load(Ordering::Relaxed)
    }

    /// The socket it answers.
    pub fn socket(&self) -> &std::path::Path {
        &self.socket
    }

    /// Stops the thread and reports.
    ///
    /// # Errors
    /// A failure that ended the thread early.
    pub fn stop(mut self) -> Result<ServerReport, IpcError> {
        self.finish()
    }

    fn finish(&mut self) -> Result<ServerReport, IpcError> {
        self.stop.store(true, Ordering::Release);
        let r = match self.thread.take() {
            Some(t) => t.join().map_err(|_| IpcError::ice("command server thread", "panicked"))?,
            None => Ok(ServerReport::default()),
        };
        let _ = std::fs::remove_file(&self.socket);
        r
    }
}

impl Drop for ServerHandle {
    fn drop(&mut self) {
        if self.thread.is_some() {
            let _ = self.finish();
        }
    }
}

/// Answers one request: validate, hand on, respond. Exposed for tests and for a daemon that polls itself.
pub fn handle<K: CommandSink>(
    validator: &mut Validator,
    sink: &mut K,
    report: &mut ServerReport,
    req: &CommandRequest,
) -> CommandResponse {
    match validator.check(req) {
        Ok(cmd) => {
            if sink.push(cmd) {
                validator.accepted(&cmd);
                report.accepted += 1;
                tracing::info!("command accepted: {cmd}");
                CommandResponse::new(status::ACCEPTED, report.accepted, validator.walls(), "")
            } else {
                report.busy += 1;
                tracing::warn!("command refused, the loop's queue is full: {cmd}");
                CommandResponse::new(
                    status::BUSY,
                    report.accepted,
                    validator.walls(),
                    "the loop's command queue is full; nothing changed, try again",
                )
            }
        }
        Err(e) => {
            report.rejected += 1;
            tracing::warn!("command rejected: {e}");
            CommandResponse::new(status::REJECTED, report.accepted, validator.walls(), &e.to_string())
        }
    }
}

/// Binds the socket (mode 0660: the folder and the peer check decide who reaches it) and starts the server
/// thread; the socket accepts connections when this returns.
///
/// # Errors
/// [`IpcError`] if the socket cannot be bound (e.g. its folder is missing) or the thread cannot start.
pub fn spawn<K: CommandSink>(sink: K, settings: ServerSettings) -> Result<ServerHandle, IpcError> {
    let path = settings.socket.clone();
    if std::fs::symlink_metadata(&path).is_ok_and(|m| m.file_type().is_socket()) {
        let _ = std::fs::remove_file(&path); // a dead daemon's; the caller holds the instance lock
    }
    let listener = UnixListener::bind(&path)
        .map_err(|e| IpcError::ice(format!("binding the command socket {}", path.display()), e))?;
    let _ = std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o660));
    listener.set_nonblocking(true).map_err(|e| IpcError::ice("command socket", e))?;
    let stop = Arc::new(AtomicBool::new(false));
    let accepted = Arc::new(AtomicU64::new(0));
    let thread = {
        let (stop, accepted) = (Arc::clone(&stop), Arc::clone(&accepted));
        std::thread::Builder::new()
            .name("taud-ipc-cmd".into())
            .spawn(move || Ok(run(sink, listener, &settings, &stop, &accepted)))
            .map_err(|e| IpcError::ice("spawning thread taud-ipc-cmd", e))?
    };
    Ok(ServerHandle { stop, accepted, socket: path, thread: Some(thread) })
}

/// One client connection: the bytes of the request being read.
struct Conn {
    stream: UnixStream,
    buf: [u8; size_of::<CommandRequest>()],
    len: usize,
}

fn respond(stream: &mut UnixStream, resp: &CommandResponse) -> bool {
    let _ = stream.set_nonblocking(false);
    let _ = stream.set_write_timeout(Some(Duration::from_millis(100)));
    let ok = stream.write_all(wire::bytes(resp)).is_ok();
    let _ = stream.set_nonblocking(true);
    ok
}

fn peer(stream: &UnixStream) -> Result<(u32, u32), String> {
    nix::sys::socket::getsockopt(stream, nix::sys::socket::sockopt::PeerCredentials)
        .map(|c| (c.uid(), c.gid()))
        .map_err(|e| format!("cannot tell who is calling: {e}"))
}

/// Requests one connection may have answered per poll (a flooding client cannot keep the server to itself).
const REQUESTS_PER_POLL_MAX: usize = 16;

/// Reads and answers what `c` sent; `false`: the connection is done (closed, broken, or not reading).
fn serve<K: CommandSink>(
    c: &mut Conn,
    validator: &mut Validator,
    sink: &mut K,
    report: &mut ServerReport,
    accepted: &AtomicU64,
) -> bool {
    let mut answered = 0;
    while answered < REQUESTS_PER_POLL_MAX {
        match c.stream.read(&mut c.buf[c.len..]) {
            Ok(0) => return false,
            Ok(n) => c.len += n,
            Err(e) if e.kind() == ErrorKind::WouldBlock => return true,
            Err(e) if e.kind() == ErrorKind::Interrupted => continue,
            Err(_) => return false,
        }
        if c.len < c.buf.len() {
            continue;
        }
        c.len = 0;
        answered += 1;
        let Some(req) = wire::from_bytes::<CommandRequest>(&c.buf) else { return false };
        let resp = handle(validator, sink, report, &req);
        accepted.store(report.accepted, Ordering::Relaxed);
        if !respond(&mut c.stream, &resp) {
            return false;
        }
    }
    true
}

fn run<K: CommandSink>(
    mut sink: K,
    listener: UnixListener,
    settings: &ServerSettings,
    stop: &AtomicBool,
    accepted: &AtomicU64,
) -> ServerReport {
    let mut validator = Validator::new(settings.limits, settings.initial_walls);
    let mut report = ServerReport::default();
    let mut conns: Vec<Conn> = Vec::with_capacity(COMMAND_CLIENTS_MAX);
    while !stop.load(Ordering::Acquire) {
        // New connections: the peer is checked once, at the door.
        loop {
            let mut stream = match listener.accept() {
                Ok((s, _)) => s,
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) => {
                    tracing::warn!("command socket: accept failed: {e}");
                    break;
                }
            };
            let refuse = |stream: &mut UnixStream, why: &str, st: u32| {
                let resp = CommandResponse::new(st, 0, 0, why);
                let _ = respond(stream, &resp);
            };
            match peer(&stream).and_then(|(uid, gid)| settings.access.check(uid, gid)) {
                Ok(()) if conns.len() < COMMAND_CLIENTS_MAX => {
                    let _ = stream.set_nonblocking(true);
                    conns.push(Conn { stream, buf: [0; size_of::<CommandRequest>()], len: 0 });
                }
                Ok(()) => refuse(
                    &mut stream,
                    &format!("busy: already {COMMAND_CLIENTS_MAX} command connections; try again later"),
                    status::BUSY,
                ),
                Err(why) => {
                    report.refused_peers += 1;
                    if report.refused_peers.is_power_of_two() {
                        tracing::warn!("command connection refused ({} so far): {why}", report.refused_peers);
                    }
                    refuse(&mut stream, &why, status::REJECTED);
                }
            }
        }
        // Requests: read what is there, answer each whole one (a bounded number per connection and poll).
        conns.retain_mut(|c| serve(c, &mut validator, &mut sink, &mut report, accepted));
        std::thread::sleep(settings.poll);
    }
    report
}
