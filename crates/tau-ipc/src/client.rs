//! The client side, for monitors and tools: [`Reader`] (the state or statistics stream), [`FaultListener`]
//! (both iceoryx2) and [`CommandClient`] (the daemon's command socket). Clients only *open* services; until the daemon has created them, `connect` says
//! "not yet" and can be retried. A daemon (its gateway) creates its services anew each time it starts, so a
//! [`Reader`] whose service has had no publisher for a second lets it go and opens the new one: it reads on
//! across a restart; it tells the daemon is away by [`Reader::publishers`] being 0. A [`FaultListener`] does not
//! follow a restart: open it again.
//!
//! Not here: creating services (`publisher.rs`, `server.rs`).

use std::fmt::Debug;
use std::io::{ErrorKind, Read, Write};
use std::os::unix::net::UnixStream;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use crate::command::{CommandRequest, CommandResponse};
use crate::root::IpcRoot;
use crate::services::{IpcError, ServiceNames, node};
use crate::state::{State, Stats};
use crate::wire;

/// A payload a [`Reader`] can read.
pub trait Topic: Debug + Copy + ZeroCopySend + 'static {
    /// The service of this topic.
    fn service(names: &ServiceNames) -> ServiceName;
}

impl Topic for State {
    fn service(names: &ServiceNames) -> ServiceName {
        names.state()
    }
}

impl Topic for Stats {
    fn service(names: &ServiceNames) -> ServiceName {
        names.stats()
    }
}

struct Open<T: Topic> {
    // Field order: the subscriber before its service.
    sub: Subscriber<ipc::Service, T, ()>,
    svc: PubSubFactory<ipc::Service, T, ()>,
}

/// Reads one publish-subscribe topic, opening the service when it appears.
pub struct Reader<T: Topic> {
    open: Option<Open<T>>,
    node: Node<ipc::Service>,
    names: ServiceNames,
    buffer: usize,
    waiting_for: Option<String>,
    /// Since when the open service has had no publisher.
    orphaned_since: Option<Instant>,
}

/// A service without a publisher for this long is given up and opened anew: its gateway died or replaced it, and
/// a gateway creates its services anew at every start.
const ORPHANED_FOR: Duration = Duration::from_secs(1);

impl<T: Topic> Reader<T> {
    /// A reader with its own node (`node_name`) and a queue of `buffer` samples (≤ the service's maximum,
    /// 256 for the state). Does not open anything yet; removes the dead nodes of `names`' services
    /// ([`crate::services::remove_dead_nodes`]).
    ///
    /// # Errors
    /// [`IpcError`] if the node cannot be created.
    pub fn new(names: ServiceNames, node_name: &str, buffer: usize) -> Result<Reader<T>, IpcError> {
        let node = node(node_name)?;
        // A monitor killed earlier leaves its slots taken until somebody removes its dead node.
        crate::services::remove_dead_nodes(&names);
        Ok(Reader { open: None, node, names, buffer, waiting_for: None, orphaned_since: None })
    }

    /// Opens the service if it is not open yet. `Ok(false)`: it does not exist (no daemon yet).
    ///
    /// # Errors
    /// [`IpcError`] for anything but a missing service (e.g. an incompatible payload version).
    pub fn connect(&mut self) -> Result<bool, IpcError> {
        if self.open.is_some() {
            return Ok(true);
        }
        let name = T::service(&self.names);
        let svc = match self.node.service_builder(&name).publish_subscribe::<T>().open() {
            Ok(svc) => svc,
            // Not there, going away, or half made or half removed (the gateway died or is starting again;
            // another user scribbled on its segments): "not yet", and the reason kept for the caller.
            Err(
                e @ (PublishSubscribeOpenError::DoesNotExist
                | PublishSubscribeOpenError::IsMarkedForDestruction
                | PublishSubscribeOpenError::VersionMismatch
                | PublishSubscribeOpenError::ServiceInCorruptedState
                | PublishSubscribeOpenError::HangsInCreation
                | PublishSubscribeOpenError::InternalFailure
                // A service being created is readable by its creator only until iceoryx2 sets its permissions.
                | PublishSubscribeOpenError::InsufficientPermissions),
            ) => {
                self.waiting_for = Some(format!("{e:?}"));
                return Ok(false);
            }
            Err(e) => return Err(IpcError::ice(format!("opening {name}"), e)),
        };
        let sub = svc
            .subscriber_builder()
            .buffer_size(self.buffer)
            .history_request(1)
            .create()
            .map_err(|e| IpcError::ice(format!("subscribing to {name}"), e))?;
        self.open = Some(Open { sub, svc });
        Ok(true)
    }

    /// Why the last [`Reader::connect`] found no service to open (`DoesNotExist`: no daemon yet, or a gateway
    /// creating its services again; others: a gateway that is starting again, or a service left damaged, which
    /// the gateway's next start or check replaces).
    pub fn waiting_for(&self) -> Option<&str> {
        self.waiting_for.as_deref()
    }

    /// Whether the service is open.
    pub fn is_connected(&self) -> bool {
        self.open.is_some()
    }

    /// Publishers on the service now (0: the daemon is away; `None`: not open).
    pub fn publishers(&self) -> Option<usize> {
        self.open.as_ref().map(|o| o.svc.dynamic_config().number_of_publishers())
    }

    /// The next sample, copied out of shared memory. `Ok(None)`: nothing new (or not connected).
    ///
    /// # Errors
    /// [`IpcError`] if receiving fails.
    pub fn receive(&mut self) -> Result<Option<T>, IpcError> {
        let Some(open) = &self.open else { return Ok(None) };
        match open.sub.receive() {
            Ok(Some(sample)) => {
                self.orphaned_since = None;
                Ok(Some(*sample.payload()))
            }
            Ok(None) => {
                if open.svc.dynamic_config().number_of_publishers() > 0 {
                    self.orphaned_since = None;
                } else if self.orphaned_since.get_or_insert_with(Instant::now).elapsed() >= ORPHANED_FOR {
                    // Reopened by the next `connect` (the same service if it still exists, else its replacement).
                    self.open = None;
                    self.orphaned_since = None;
                }
                Ok(None)
            }
            Err(e) => Err(IpcError::ice("receiving", e)),
        }
    }

    /// The node.
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }
}

/// Listens for fault events (`<instance>/faults`): ids are fault cause codes, or
/// [`crate::services::FAULT_CLEARED_EVENT`].
pub struct FaultListener {
    listener: Listener<ipc::Service>,
    _node: Node<ipc::Service>,
}

impl FaultListener {
    /// Opens the fault event service. `Ok(None)`: it does not exist yet.
    ///
    /// # Errors
    /// [`IpcError`].
    pub fn open(names: &ServiceNames, node_name: &str) -> Result<Option<FaultListener>, IpcError> {
        let node = node(node_name)?;
        crate::services::remove_dead_nodes(names);
        let svc = match node.service_builder(&names.faults()).event().open() {
            Ok(svc) => svc,
            Err(
                iceoryx2::service::builder::event::EventOpenError::DoesNotExist
                | iceoryx2::service::builder::event::EventOpenError::IsMarkedForDestruction,
            ) => return Ok(None),
            Err(e) => return Err(IpcError::ice(format!("opening {}", names.faults()), e)),
        };
        let listener = svc.listener_builder().create().map_err(|e| IpcError::ice("creating a fault listener", e))?;
        Ok(Some(FaultListener { listener, _node: node }))
    }

    /// Event ids received within `timeout` (all pending ones, at least one if any arrived).
    ///
    /// # Errors
    /// [`IpcError`].
    pub fn wait(&self, timeout: Duration) -> Result<Vec<usize>, IpcError> {
        let mut ids = Vec::new();
        self.listener
            .timed_wait(|a| ids.push(a.id.as_value()), timeout)
            .map_err(|e| IpcError::ice("waiting for fault events", e))?;
        Ok(ids)
    }
}

/// Why a command got no response.
#[derive(Debug, thiserror::Error)]
pub enum CommandClientError {
    /// The command socket is not there or nobody answers it: the daemon is not running.
    #[error("no daemon: nothing answers the command socket {0}")]
    NoDaemon(String),
    /// No response within the timeout.
    #[error("no response within {0:?}")]
    Timeout(Duration),
    /// The socket could not be used (e.g. this user may not enter its folder).
    #[error("the command socket {path}: {source}")]
    Io {
        /// The socket.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// iceoryx2 failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

/// Sends commands to the daemon over its command socket (`root.rs`: in the runtime folder, next to the iceoryx2
/// root) and waits for their responses. The daemon checks who is calling: its own user, root and the members
/// of its `[ipc] command_group` may command; anybody else gets a rejection saying so.
pub struct CommandClient {
    socket: PathBuf,
    stream: Option<UnixStream>,
}

impl CommandClient {
    /// A client of `names`' daemon (`_label` names the client in logs; kept for the callers of the iceoryx2
    /// version); connects on first use, and again after the daemon restarted.
    ///
    /// # Errors
    /// None today (kept fallible for the callers).
    pub fn new(names: ServiceNames, _label: &str) -> Result<CommandClient, IpcError> {
        Ok(CommandClient::at(IpcRoot::get().command_socket(names.instance())))
    }

    /// A client of the socket at `socket`.
    pub fn at(socket: PathBuf) -> CommandClient {
        CommandClient { socket, stream: None }
    }

    fn io(&self, source: std::io::Error) -> CommandClientError {
        CommandClientError::Io { path: self.socket.display().to_string(), source }
    }

    fn connect(&mut self) -> Result<&mut UnixStream, CommandClientError> {
        if self.stream.is_none() {
            let s = match UnixStream::connect(&self.socket) {
                Ok(s) => s,
                Err(e) if matches!(e.kind(), ErrorKind::NotFound | ErrorKind::ConnectionRefused) => {
                    return Err(CommandClientError::NoDaemon(self.socket.display().to_string()));
                }
                Err(e) => return Err(self.io(e)),
            };
            self.stream = Some(s);
        }
        Ok(self.stream.as_mut().unwrap_or_else(|| unreachable!("set above")))
    }

    fn exchange(&mut self, req: &CommandRequest, timeout: Duration) -> Result<CommandResponse, std::io::Error> {
        let stream = self.stream.as_mut().ok_or(ErrorKind::NotConnected)?;
        stream.set_write_timeout(Some(timeout))?;
        stream.set_read_timeout(Some(timeout))?;
        stream.write_all(wire::bytes(req))?;
        let mut buf = [0u8; size_of::<CommandResponse>()];
        stream.read_exact(&mut buf)?;
        wire::from_bytes(&buf).ok_or_else(|| ErrorKind::InvalidData.into())
    }

    /// Sends `req` and waits up to `timeout` for the response. A connection the daemon closed (it restarted, or
    /// refused this user) is opened once more.
    ///
    /// # Errors
    /// [`CommandClientError`].
    pub fn send(&mut self, req: CommandRequest, timeout: Duration) -> Result<CommandResponse, CommandClientError> {
        let fresh = self.stream.is_none();
        self.connect()?;
        match self.exchange(&req, timeout) {
            Ok(r) => Ok(r),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                self.stream = None;
                Err(CommandClientError::Timeout(timeout))
            }
            Err(e) => {
                self.stream = None;
                if fresh {
                    return Err(self.io(e));
                }
                self.connect()?;
                self.exchange(&req, timeout).map_err(|e| {
                    self.stream = None;
                    self.io(e)
                })
            }
        }
    }
}
