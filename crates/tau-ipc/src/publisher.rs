//! The daemon's state publisher: a non-real-time thread that drains a [`StateSource`] (in the daemon, the
//! loop's SPSC ring of cycle telemetry) and publishes every state on `<instance>/state`, a [`Stats`] summary on
//! `<instance>/stats` every `stats_period`, and fault transitions on the `<instance>/faults` event service.
//! It creates the services (clients only open them).
//!
//! The real-time thread never touches iceoryx2: a loan allocates, and a new subscriber makes the next `send`
//! open connections. Here both only cost this thread time; if it falls behind, the loop's ring fills and the
//! loop drops and counts telemetry values (carried in [`State::ring_dropped`] and [`Stats::ring_dropped`]); the loop
//! never waits.
//!
//! Not here: turning cycle telemetry into states (`taud`'s `bridge.rs`), reading (`client.rs`).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use iceoryx2::identifiers::UniqueServiceId;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use crate::services::{
    FAULT_CLEARED_EVENT, FAULT_EVENT_ID_MAX, HISTORY, IpcError, NODES_MAX, STATE_BUFFER_MAX, STATE_SUBSCRIBERS_MAX,
    ServiceNames, node, spawn_ready,
};
use crate::state::{MODE_FAULT, PHASES, PhaseSummary, STATE_VERSION, STATS_VERSION, State, Stats};

/// Where the publisher gets its states.
pub trait StateSource: Send + 'static {
    /// The next state, if one is waiting. Never blocks.
    fn pop(&mut self) -> Option<State>;
    /// Records the producer dropped (queue full) since start.
    fn dropped(&self) -> u64;
    /// Per-phase timing of the states popped since the previous call; starts a new window.
    fn take_phase_summaries(&mut self) -> [PhaseSummary; PHASES];
}

/// How the publisher runs.
#[derive(Clone, Debug)]
pub struct PublisherSettings {
    /// Service names.
    pub names: ServiceNames,
    /// iceoryx2 node name.
    pub node_name: String,
    /// Sleep between drains (1 ms keeps up with a 1 kHz loop in batches of one or two).
    pub poll: Duration,
    /// Statistics period.
    pub stats_period: Duration,
}

impl PublisherSettings {
    /// Defaults for `names`: node `taud-publisher`, poll 1 ms, statistics every second.
    pub fn new(names: ServiceNames) -> PublisherSettings {
        PublisherSettings {
            node_name: format!("{}-publisher", names.instance()),
            names,
            poll: Duration::from_millis(1),
            stats_period: Duration::from_secs(1),
        }
    }
}

#[derive(Debug, Default)]
struct Counters {
    published: AtomicU64,
    publish_failed: AtomicU64,
    faults: AtomicU64,
    stats: AtomicU64,
    dead_node_steps: AtomicU64,
}

/// What the publisher did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PublisherReport {
    /// States published.
    pub published: u64,
    /// States lost on the way out (loan or send failed).
    pub publish_failed: u64,
    /// Records the source dropped.
    pub ring_dropped: u64,
    /// Fault transitions announced (entering and leaving).
    pub fault_events: u64,
    /// Statistics samples published.
    pub stats_published: u64,
}

/// The running publisher. Dropping it stops the thread (after a final drain).
pub struct PublisherHandle {
    stop: Arc<AtomicBool>,
    counters: Arc<Counters>,
    thread: Option<JoinHandle<Result<u64, IpcError>>>,
}

impl PublisherHandle {
    /// States published so far.
    pub fn published(&self) -> u64 {
        self.counters.published.load(Ordering::Relaxed)
    }

    /// Whether the thread still runs (it ends early on an iceoryx2 failure, which [`PublisherHandle::stop`]
    /// then returns).
    pub fn is_running(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }

    /// How many removals of dead nodes have ended (one starts when the services are created, and again
    /// each time they are re-created; see `spawn_dead_node_removal`).
    pub fn dead_node_steps(&self) -> u64 {
        self.counters.dead_node_steps.load(Ordering::Acquire)
    }

    /// Its counts so far (`ring_dropped`: 0, known to the source).
    pub fn report(&self) -> PublisherReport {
        let c = &self.counters;
        PublisherReport {
            published: c.published.load(Ordering::Relaxed),
            publish_failed: c.publish_failed.load(Ordering::Relaxed),
            ring_dropped: 0,
            fault_events: c.faults.load(Ordering::Relaxed),
            stats_published: c.stats.load(Ordering::Relaxed),
        }
    }

    /// Stops the thread after a final drain and reports.
    ///
    /// # Errors
    /// An iceoryx2 failure that ended the thread early.
    pub fn stop(mut self) -> Result<PublisherReport, IpcError> {
        self.finish()
    }

    fn finish(&mut self) -> Result<PublisherReport, IpcError> {
        self.stop.store(true, Ordering::Release);
        let ring_dropped = match self.thread.take() {
            Some(t) => t.join().map_err(|_| IpcError::ice("publisher thread", "panicked"))??,
            None => 0,
        };
        let c = &self.counters;
        Ok(PublisherReport {
            published: c.published.load(Ordering::Relaxed),
            publish_failed: c.publish_failed.load(Ordering::Relaxed),
            ring_dropped,
            fault_events: c.faults.load(Ordering::Relaxed),
            stats_published: c.stats.load(Ordering::Relaxed),
        })
    }
}

impl Drop for PublisherHandle {
    fn drop(&mut self) {
        if self.thread.is_some() {
            let _ = self.finish();
        }
    }
}

/// Starts the publisher thread; returns once the services exist (so a client started afterwards finds them).
///
/// # Errors
/// [`IpcError`] if the node or a service cannot be created (e.g. an incompatible service of the same name).
pub fn spawn<S: StateSource>(source: S, settings: PublisherSettings) -> Result<PublisherHandle, IpcError> {
    let stop = Arc::new(AtomicBool::new(false));
    let counters = Arc::new(Counters::default());
    let thread = {
        let (stop, counters) = (Arc::clone(&stop), Arc::clone(&counters));
        spawn_ready("taud-ipc-pub", move |ready| run(source, &settings, &stop, &counters, ready))?
    };
    Ok(PublisherHandle { stop, counters, thread: Some(thread) })
}

/// Creates a service anew with `build` (a `create`, never an `open`): whatever of that name exists is removed by
/// force first. The publisher never trusts what it finds: another local user may have scribbled on the segments
/// of an earlier service (its management data damaged where a plain `open` still succeeds, so that the gateway
/// would publish into it while every monitor that opens it dies in iceoryx2), or created one first with other
/// settings. If the creation still fails (somebody created it again in between), it removes and creates once
/// more. Clients that still hold the old service see no publisher and open the new one (`Reader` does that by
/// itself).
#[allow(unsafe_code)]
pub(crate) fn create_anew<T, E: std::fmt::Debug>(
    node: &Node<ipc::Service>,
    name: &ServiceName,
    pattern: MessagingPattern,
    mut build: impl FnMut() -> Result<T, E>,
) -> Result<T, IpcError> {
    let remove = || {
        // SAFETY: iceoryx2 asks that no other process use the service. The daemon's instance lock makes this
        // gateway its only publisher (an earlier gateway has exited or been killed before this one starts);
        // clients may still map the old segments (their mappings stay valid after the files are removed, they
        // just carry no more data).
        match unsafe { node.force_remove_service(name, pattern) } {
            Ok(true) => tracing::info!("{name}: an earlier service of this name removed"),
            Ok(false) => {}
            Err(e) => tracing::warn!("{name}: removing an earlier service of this name failed: {e:?}"),
        }
    };
    remove();
    let first = match build() {
        Ok(t) => return Ok(t),
        Err(e) => e,
    };
    tracing::warn!("{name}: cannot create it ({first:?}); removing what is there and creating it once more");
    remove();
    build().map_err(|e| IpcError::ice(format!("creating {name} (after removing what was there)"), e))
}

/// A service (kept alive with its port) and its publisher.
type ServiceAndPublisher<T> = (PubSubFactory<ipc::Service, T, ()>, Publisher<ipc::Service, T, ()>);

/// A publish-subscribe service the daemon creates (history 1, safe overflow, bounded subscribers) and its
/// publisher, which discards rather than waits when a subscriber is full.
fn daemon_publisher<T: std::fmt::Debug + ZeroCopySend>(
    node: &Node<ipc::Service>,
    name: &ServiceName,
    buffer_max: usize,
) -> Result<ServiceAndPublisher<T>, IpcError> {
    let svc = create_anew(node, name, MessagingPattern::PublishSubscribe, || {
        node.service_builder(name)
            .publish_subscribe::<T>()
            .history_size(HISTORY)
            .subscriber_max_buffer_size(buffer_max)
            .subscriber_max_borrowed_samples(4)
            .max_subscribers(STATE_SUBSCRIBERS_MAX)
            .max_publishers(1)
            .max_nodes(NODES_MAX)
            .enable_safe_overflow(true)
            .create()
    })?;
    let publisher = svc
        .publisher_builder()
        .backpressure_strategy(BackpressureStrategy::DiscardData)
        .create()
        .map_err(|e| IpcError::ice(format!("creating the publisher of {name}"), e))?;
    Ok((svc, publisher))
}

/// The daemon's three services (kept alive by their port factories).
struct Services {
    state: PubSubFactory<ipc::Service, State, ()>,
    stats: PubSubFactory<ipc::Service, Stats, ()>,
    faults: iceoryx2::service::port_factory::event::PortFactory<ipc::Service>,
}

/// The ports on them (dropped before the services: `Ports` declares them first).
struct Publishers {
    state: Publisher<ipc::Service, State, ()>,
    stats: Publisher<ipc::Service, Stats, ()>,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
}

/// The services of one creation and the ports on them (fields in drop order).
struct Ports {
    publishers: Publishers,
    services: Services,
}

/// How many replaced generations of its services the publisher keeps before it gives up and ends (the daemon
/// then starts a new gateway): each replacement is one more set of mapped segments, and only somebody deleting
/// the service files again and again (a member of the runtime folder's group) makes more than one or two.
const RETIRED_MAX: usize = 16;

impl Ports {
    fn open(node: &Node<ipc::Service>, names: &ServiceNames) -> Result<Ports, IpcError> {
        let (state, state_pub) = daemon_publisher::<State>(node, &names.state(), STATE_BUFFER_MAX)?;
        let (stats, stats_pub) = daemon_publisher::<Stats>(node, &names.stats(), 16)?;
        let faults = create_anew(node, &names.faults(), MessagingPattern::Event, || {
            node.service_builder(&names.faults())
                .event()
                .max_notifiers(1)
                .max_listeners(STATE_SUBSCRIBERS_MAX)
                .max_nodes(NODES_MAX)
                .event_id_max_value(FAULT_EVENT_ID_MAX)
                .create()
        })?;
        let notifier =
            faults.notifier_builder().create().map_err(|e| IpcError::ice("creating the fault notifier", e))?;
        Ok(Ports {
            publishers: Publishers { state: state_pub, stats: stats_pub, notifier },
            services: Services { state, stats, faults },
        })
    }

    /// Whether each of the three names still leads to the service this publisher created (the same unique id).
    /// iceoryx2 removes a service's files by name when its last holder lets go, so the last reader of a replaced
    /// service deletes the new one's files; and a member of the runtime folder's group can delete them and create
    /// a service of their own under the name, or scribble on the file. In each case the name no longer leads here.
    fn reachable(&self, names: &ServiceNames) -> bool {
        use iceoryx2::service::port_factory::PortFactory as _;
        let cfg = crate::root::config();
        let leads_here = |name: &ServiceName, p: MessagingPattern, ours: UniqueServiceId| {
            match <ipc::Service as iceoryx2::service::Service>::details(name, cfg, p) {
                Ok(Some(d)) => d.static_details.unique_service_id() == ours,
                Ok(None) => false,
                // Interrupted: ask again next time. Anything else (unreadable, another version, damaged): the
                // name does not lead to this service.
                Err(e) => matches!(e, iceoryx2::service::ServiceDetailsError::Interrupt),
            }
        };
        let s = &self.services;
        leads_here(&names.state(), MessagingPattern::PublishSubscribe, s.state.unique_service_id())
            && leads_here(&names.stats(), MessagingPattern::PublishSubscribe, s.stats.unique_service_id())
            && leads_here(&names.faults(), MessagingPattern::Event, s.faults.unique_service_id())
    }
}

/// Removes this instance's dead nodes ([`crate::services::remove_dead_nodes`]: monitors or gateways killed with
/// SIGKILL, or ones that died inside iceoryx2 on a damaged segment) once this publisher's services are new, so
/// that the dead nodes' registrations lead to sound management segments; on a thread of its own, so that
/// publishing starts at once and a slow removal (many dead monitors) is not taken for a hung gateway. Counts
/// the finished steps in `counters.dead_node_steps`.
fn spawn_dead_node_removal(names: &ServiceNames, counters: &Arc<Counters>) -> Option<JoinHandle<()>> {
    let (names, counters) = (names.clone(), Arc::clone(counters));
    let step = move || {
        let done = crate::services::remove_dead_nodes(&names);
        if let Some(why) = &done.skipped {
            tracing::warn!("{}: dead nodes not removed: {why}", names.instance());
        } else if done.removed + done.foreign + done.failed > 0 {
            tracing::info!(
                "dead nodes: {} removed, {} of other services left alone, {} not removable (another user's \
                 files, or being removed)",
                done.removed,
                done.foreign,
                done.failed
            );
        }
        counters.dead_node_steps.fetch_add(1, Ordering::Release);
    };
    match std::thread::Builder::new().name("taud-ipc-dead".into()).spawn(step) {
        Ok(t) => Some(t),
        Err(e) => {
            tracing::warn!("dead nodes not removed: cannot start a thread ({e})");
            None
        }
    }
}

fn run<S: StateSource>(
    mut source: S,
    settings: &PublisherSettings,
    stop: &AtomicBool,
    counters: &Arc<Counters>,
    ready: &std::sync::mpsc::Sender<()>,
) -> Result<u64, IpcError> {
    let names = &settings.names;
    let mut node = node(&settings.node_name)?;
    let mut ports = Ports::open(&node, names)?;
    // Services this publisher created and then replaced (see `Ports::reachable`), each with the node that
    // created it: a node holds one registration per service name, so a new service of the same name needs a
    // node of its own while the old one lives.
    let mut retired: Vec<(Services, Node<ipc::Service>)> = Vec::with_capacity(RETIRED_MAX);
    let _ = ready.send(());
    let mut dead_node_removal = spawn_dead_node_removal(names, counters);

    let mut last_mode: Option<u8> = None;
    let mut window_start = Instant::now();
    let mut window_first_cycle: Option<u64> = None;
    let mut last_state = State::default();
    let (mut published, mut failed) = (0u64, 0u64);
    loop {
        let stopping = stop.load(Ordering::Acquire);
        let mut drained = 0usize;
        while let Some(mut state) = source.pop() {
            drained += 1;
            state.version = STATE_VERSION;
            state.ring_dropped = source.dropped();
            match ports.publishers.state.send_copy(state) {
                Ok(_) => published += 1,
                Err(e) => {
                    failed += 1;
                    if failed.is_power_of_two() {
                        tracing::warn!("state not published ({failed} so far): {e:?}");
                    }
                }
            }
            let was_fault = last_mode == Some(MODE_FAULT);
            let is_fault = state.mode == MODE_FAULT;
            let event = match (was_fault, is_fault) {
                (false, true) => Some(usize::from(state.fault_cause)),
                (true, false) => Some(FAULT_CLEARED_EVENT),
                _ => None,
            };
            if let Some(id) = event {
                match ports.publishers.notifier.notify_with_custom_event_id(EventId::new(id)) {
                    Ok(_) => {
                        counters.faults.fetch_add(1, Ordering::Relaxed);
                    }
                    Err(e) => tracing::warn!("fault event {id} not announced: {e:?}"),
                }
            }
            last_mode = Some(state.mode);
            window_first_cycle.get_or_insert(state.cycle);
            last_state = state;
        }
        counters.published.store(published, Ordering::Relaxed);
        counters.publish_failed.store(failed, Ordering::Relaxed);
        if drained == 0 {
            // Connects late subscribers and hands them the history even while the loop is not publishing.
            let _ = ports.publishers.state.update_connections();
        }
        let elapsed = window_start.elapsed();
        if elapsed >= settings.stats_period || stopping {
            let cycles = window_first_cycle.map_or(0, |first| last_state.cycle.saturating_sub(first) + 1);
            let stats = Stats {
                version: STATS_VERSION,
                cycle: last_state.cycle,
                published,
                ring_dropped: source.dropped(),
                publish_failed: failed,
                overruns: u64::from(last_state.overruns),
                window_s: elapsed.as_secs_f64(),
                rate_hz: cycles as f64 / elapsed.as_secs_f64().max(1e-9),
                phases: source.take_phase_summaries(),
                ..Stats::default()
            };
            if ports.publishers.stats.send_copy(stats).is_ok() {
                counters.stats.fetch_add(1, Ordering::Relaxed);
            }
            window_start = Instant::now();
            window_first_cycle = None;
            if !stopping && !ports.reachable(names) {
                if retired.len() == RETIRED_MAX {
                    return Err(IpcError::ice(
                        format!("{}: services replaced {RETIRED_MAX} times", names.instance()),
                        "somebody keeps deleting or replacing them; ending (the daemon starts a new gateway)",
                    ));
                }
                tracing::warn!(
                    "{}: a name no longer leads to our service (its files removed or replaced); creating them again",
                    names.instance()
                );
                // The replaced services stay alive (without ports) until this publisher ends: their readers see
                // no publisher and move to the new ones, and none of them is the last holder, whose letting go
                // would delete the new services' files by name.
                let fresh = crate::services::node(&format!("{}-{}", settings.node_name, retired.len() + 1))?;
                let old = std::mem::replace(&mut ports, Ports::open(&fresh, names)?);
                if dead_node_removal.as_ref().is_none_or(JoinHandle::is_finished) {
                    dead_node_removal = spawn_dead_node_removal(names, counters);
                }
                drop(old.publishers);
                retired.push((old.services, std::mem::replace(&mut node, fresh)));
            }
        }
        if stopping {
            // One final drain after the request (a source that never runs dry must not keep us here).
            // The current services first, then the replaced ones (a replaced one whose last holder we are
            // would otherwise delete the current one's files on the way out).
            drop(ports);
            drop(retired);
            if let Some(t) = dead_node_removal {
                let _ = t.join();
            }
            return Ok(source.dropped());
        }
        std::thread::sleep(settings.poll);
    }
}
