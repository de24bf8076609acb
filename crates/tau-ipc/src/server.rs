//! The daemon's command server: a non-real-time thread that answers `<instance>/commands`. Each request is
//! validated ([`Validator`]); an accepted command goes to a [`CommandSink`] — in the daemon, a lock-free SPSC
//! queue the loop empties at a cycle boundary — and a rejected one gets a response naming the field and the
//! allowed range, and changes nothing.
//!
//! Not here: applying the command (the loop), the request layout (`command.rs`).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use crate::command::{Command, CommandLimits, CommandRequest, CommandResponse, Validator, status};
use crate::services::{COMMAND_CLIENTS_MAX, IpcError, NODES_MAX, ServiceNames, node, spawn_ready};

/// Where accepted commands go.
pub trait CommandSink: Send + 'static {
    /// Hands `cmd` on; `false` if there is no room (the request is answered "busy" and not counted).
    fn push(&mut self, cmd: Command) -> bool;
}

/// How the server runs.
#[derive(Clone, Debug)]
pub struct ServerSettings {
    /// Service names.
    pub names: ServiceNames,
    /// iceoryx2 node name.
    pub node_name: String,
    /// Sleep between polls for requests.
    pub poll: Duration,
    /// What requests may ask for.
    pub limits: CommandLimits,
    /// Walls the loop starts with.
    pub initial_walls: usize,
}

impl ServerSettings {
    /// Defaults for `names`: node `<instance>-commands`, poll 2 ms.
    pub fn new(names: ServiceNames, limits: CommandLimits, initial_walls: usize) -> ServerSettings {
        ServerSettings {
            node_name: format!("{}-commands", names.instance()),
            names,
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
}

/// The running server; dropping it stops the thread.
pub struct ServerHandle {
    stop: Arc<AtomicBool>,
    accepted: Arc<AtomicU64>,
    thread: Option<JoinHandle<Result<ServerReport, IpcError>>>,
}

impl ServerHandle {
    /// Commands accepted so far.
    pub fn accepted(&self) -> u64 {
        self.accepted.load(Ordering::Relaxed)
    }

    /// Stops the thread and reports.
    ///
    /// # Errors
    /// An iceoryx2 failure that ended the thread early.
    pub fn stop(mut self) -> Result<ServerReport, IpcError> {
        self.finish()
    }

    fn finish(&mut self) -> Result<ServerReport, IpcError> {
        self.stop.store(true, Ordering::Release);
        match self.thread.take() {
            Some(t) => t.join().map_err(|_| IpcError::ice("command server thread", "panicked"))?,
            None => Ok(ServerReport::default()),
        }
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

/// Starts the server thread; returns once the service exists.
///
/// # Errors
/// [`IpcError`] if the node or the service cannot be created.
pub fn spawn<K: CommandSink>(sink: K, settings: ServerSettings) -> Result<ServerHandle, IpcError> {
    let stop = Arc::new(AtomicBool::new(false));
    let accepted = Arc::new(AtomicU64::new(0));
    let thread = {
        let (stop, accepted) = (Arc::clone(&stop), Arc::clone(&accepted));
        spawn_ready("taud-ipc-cmd", move |ready| run(sink, &settings, &stop, &accepted, ready))?
    };
    Ok(ServerHandle { stop, accepted, thread: Some(thread) })
}

fn run<K: CommandSink>(
    mut sink: K,
    settings: &ServerSettings,
    stop: &AtomicBool,
    accepted: &AtomicU64,
    ready: &std::sync::mpsc::Sender<()>,
) -> Result<ServerReport, IpcError> {
    let names = &settings.names;
    let node = node(&settings.node_name)?;
    let svc = node
        .service_builder(&names.commands())
        .request_response::<CommandRequest, CommandResponse>()
        .max_servers(2)
        .max_clients(COMMAND_CLIENTS_MAX)
        .max_nodes(NODES_MAX)
        .max_active_requests_per_client(4)
        .max_response_buffer_size(4)
        .open_or_create()
        .map_err(|e| IpcError::ice(format!("creating {}", names.commands()), e))?;
    let server = svc.server_builder().create().map_err(|e| IpcError::ice("creating the command server", e))?;
    let _ = ready.send(());
    let mut validator = Validator::new(settings.limits, settings.initial_walls);
    let mut report = ServerReport::default();
    while !stop.load(Ordering::Acquire) {
        loop {
            let active = match server.receive() {
                Ok(Some(active)) => active,
                Ok(None) => break,
                Err(e) => {
                    tracing::warn!("receiving a command failed: {e:?}");
                    break;
                }
            };
            let response = handle(&mut validator, &mut sink, &mut report, active.payload());
            accepted.store(report.accepted, Ordering::Relaxed);
            if let Err(e) = active.send_copy(response) {
                tracing::warn!("a command's response could not be sent: {e:?}");
            }
        }
        std::thread::sleep(settings.poll);
    }
    Ok(report)
}
