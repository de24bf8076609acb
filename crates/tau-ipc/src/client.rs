//! The client side, for monitors and tools: [`Reader`] (the state or statistics stream), [`FaultListener`]
//! and [`CommandClient`]. Clients only *open* services; until the daemon has created them, `connect` says
//! "not yet" and can be retried. An opened service outlives a daemon restart (this client keeps it), and the
//! restarted daemon's publisher joins it, so a reader keeps reading; a reader tells the daemon is away by
//! [`Reader::publishers`] being 0.
//!
//! Not here: creating services (`publisher.rs`, `server.rs`).

use std::fmt::Debug;
use std::time::{Duration, Instant};

use iceoryx2::port::client::Client;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use crate::command::{CommandRequest, CommandResponse};
use crate::services::{IpcError, ServiceNames, node};
use crate::state::{State, Stats};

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
}

impl<T: Topic> Reader<T> {
    /// A reader with its own node (`node_name`) and a queue of `buffer` samples (≤ the service's maximum,
    /// 256 for the state). Does not open anything yet.
    ///
    /// # Errors
    /// [`IpcError`] if the node cannot be created.
    pub fn new(names: ServiceNames, node_name: &str, buffer: usize) -> Result<Reader<T>, IpcError> {
        Ok(Reader { open: None, node: node(node_name)?, names, buffer })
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
            Err(PublishSubscribeOpenError::DoesNotExist) => return Ok(false),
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
            Ok(Some(sample)) => Ok(Some(*sample.payload())),
            Ok(None) => Ok(None),
            Err(e) => Err(IpcError::ice("receiving", e)),
        }
    }

    /// The node (e.g. for `try_cleanup_dead_nodes`).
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
        let svc = match node.service_builder(&names.faults()).event().open() {
            Ok(svc) => svc,
            Err(iceoryx2::service::builder::event::EventOpenError::DoesNotExist) => return Ok(None),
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
    /// The command service does not exist: the daemon is not running.
    #[error("no daemon: the command service {0} does not exist")]
    NoDaemon(String),
    /// No response within the timeout.
    #[error("no response within {0:?}")]
    Timeout(Duration),
    /// iceoryx2 failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

/// Sends commands to the daemon and waits for their responses.
pub struct CommandClient {
    client: Option<Client<ipc::Service, CommandRequest, (), CommandResponse, ()>>,
    node: Node<ipc::Service>,
    names: ServiceNames,
}

impl CommandClient {
    /// A client with its own node; opens the service on first use.
    ///
    /// # Errors
    /// [`IpcError`] if the node cannot be created.
    pub fn new(names: ServiceNames, node_name: &str) -> Result<CommandClient, IpcError> {
        Ok(CommandClient { client: None, node: node(node_name)?, names })
    }

    fn client(&mut self) -> Result<&Client<ipc::Service, CommandRequest, (), CommandResponse, ()>, CommandClientError> {
        if self.client.is_none() {
            let name = self.names.commands();
            let svc =
                match self.node.service_builder(&name).request_response::<CommandRequest, CommandResponse>().open() {
                    Ok(svc) => svc,
                    Err(iceoryx2::service::builder::request_response::RequestResponseOpenError::DoesNotExist) => {
                        return Err(CommandClientError::NoDaemon(name.to_string()));
                    }
                    Err(e) => return Err(IpcError::ice(format!("opening {name}"), e).into()),
                };
            let client = svc.client_builder().create().map_err(|e| IpcError::ice("creating a command client", e))?;
            self.client = Some(client);
        }
        Ok(self.client.as_ref().unwrap_or_else(|| unreachable!("set above")))
    }

    /// Sends `req` and waits up to `timeout` for the response.
    ///
    /// # Errors
    /// [`CommandClientError`].
    pub fn send(&mut self, req: CommandRequest, timeout: Duration) -> Result<CommandResponse, CommandClientError> {
        let client = self.client()?;
        let pending = client.send_copy(req).map_err(|e| IpcError::ice("sending a command", e))?;
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(resp) = pending.receive().map_err(|e| IpcError::ice("receiving a response", e))? {
                return Ok(*resp.payload());
            }
            if Instant::now() >= deadline {
                return Err(CommandClientError::Timeout(timeout));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
}
