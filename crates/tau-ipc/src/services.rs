//! Service names and quality of service: one place that says what the daemon creates and what clients open.
//! Every name lives under an instance prefix (`taud` by default; tests use their own), so several daemons — or
//! parallel tests — do not meet.
//!
//! | service | pattern | payload |
//! |---|---|---|
//! | `<instance>/state` | publish-subscribe, history 1 | [`crate::State`] every cycle |
//! | `<instance>/stats` | publish-subscribe, history 1 | [`crate::Stats`] every `stats_period` |
//! | `<instance>/faults` | event | id = fault cause code on entering a fault, [`FAULT_CLEARED_EVENT`] on leaving |
//!
//! Commands are not an iceoryx2 service: a Unix socket in the runtime folder (`root.rs`, `server.rs`), whose
//! caller's user the kernel names.
//!
//! Not here: threads (`publisher.rs`, `server.rs`), reading (`client.rs`).

use iceoryx2::prelude::*;

/// The default instance name (the daemon's).
pub const DEFAULT_INSTANCE: &str = "taud";
/// Event id announced on `<instance>/faults` when the loop leaves a fault.
pub const FAULT_CLEARED_EVENT: usize = 64;
/// Largest event id used on `<instance>/faults`.
pub const FAULT_EVENT_ID_MAX: usize = 64;
/// Most subscribers of the state service (each costs shared memory and one connection).
pub const STATE_SUBSCRIBERS_MAX: usize = 16;
/// Largest per-subscriber queue on the state service (samples; 256 ms at 1 kHz).
pub const STATE_BUFFER_MAX: usize = 256;
/// Samples a late subscriber gets at once (the present state).
pub const HISTORY: usize = 1;
/// Most command clients at once.
pub const COMMAND_CLIENTS_MAX: usize = 8;
/// Most nodes that may open one service.
pub const NODES_MAX: usize = 32;

/// Why a service could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// The instance gives an invalid service name.
    #[error("instance {instance:?}: not a valid iceoryx2 service name ({reason})")]
    Name {
        /// The instance.
        instance: String,
        /// iceoryx2's word.
        reason: String,
    },
    /// iceoryx2 refused.
    #[error("{what}: {reason}")]
    Iceoryx {
        /// What we tried.
        what: String,
        /// iceoryx2's word.
        reason: String,
    },
}

impl IpcError {
    /// An iceoryx2 failure while doing `what`.
    pub fn ice(what: impl Into<String>, reason: impl std::fmt::Debug) -> IpcError {
        IpcError::Iceoryx { what: what.into(), reason: format!("{reason:?}") }
    }
}

/// The service names of one instance.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ServiceNames {
    instance: String,
}

impl ServiceNames {
    /// The names under `instance` (e.g. `taud`).
    ///
    /// # Errors
    /// [`IpcError::Name`] if iceoryx2 does not accept the resulting names.
    pub fn new(instance: &str) -> Result<ServiceNames, IpcError> {
        let names = ServiceNames { instance: instance.to_string() };
        for n in ["state", "stats", "faults"] {
            ServiceName::new(&names.full(n))
                .map_err(|e| IpcError::Name { instance: instance.to_string(), reason: format!("{e:?}") })?;
        }
        Ok(names)
    }

    /// The instance.
    pub fn instance(&self) -> &str {
        &self.instance
    }

    fn full(&self, leaf: &str) -> String {
        format!("{}/{leaf}", self.instance)
    }

    fn name(&self, leaf: &str) -> ServiceName {
        // Checked in `new`.
        ServiceName::new(&self.full(leaf)).unwrap_or_else(|_| unreachable!("checked in ServiceNames::new"))
    }

    /// `<instance>/state`.
    pub fn state(&self) -> ServiceName {
        self.name("state")
    }

    /// `<instance>/stats`.
    pub fn stats(&self) -> ServiceName {
        self.name("stats")
    }

    /// `<instance>/faults`.
    pub fn faults(&self) -> ServiceName {
        self.name("faults")
    }
}

impl Default for ServiceNames {
    fn default() -> Self {
        ServiceNames { instance: DEFAULT_INSTANCE.to_string() }
    }
}

/// A node with the project's settings: iceoryx2's own signal handling off (the daemon has one shutdown
/// mechanism), and none of iceoryx2's own removal of dead nodes (on creation, on drop, on opening a service):
/// that removal walks the shared management data of *every* service a dead node used, and any local user can
/// scribble on those segments (`/dev/shm`, mode 0666 with `multi-user`). A damaged service that a dead monitor
/// or gateway is still registered in made every node creation abort inside iceoryx2 (a misaligned pointer in a
/// debug build; anything in a release build) — the next gateway's too, so none could replace the damaged
/// service, and a damaged service of another instance under the same root poisoned every process of this one.
/// Dead nodes are removed by [`remove_dead_nodes`] instead, which touches only this instance's services.
///
/// # Errors
/// [`IpcError::Iceoryx`].
pub fn node(name: &str) -> Result<Node<ipc::Service>, IpcError> {
    static CONFIG: std::sync::OnceLock<Config> = std::sync::OnceLock::new();
    let config = CONFIG.get_or_init(|| {
        let mut c = crate::root::config().clone();
        c.global.node.cleanup_dead_nodes_on_creation = false;
        c.global.node.cleanup_dead_nodes_on_destruction = false;
        c.global.service.cleanup_dead_nodes_on_open = false;
        c
    });
    node_with(name, config)
}

/// What [`remove_dead_nodes`] did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct DeadNodes {
    /// Dead nodes whose resources were removed.
    pub removed: usize,
    /// Dead nodes left alone: registered in a service of another instance, or their registrations or details
    /// unreadable.
    pub foreign: usize,
    /// Dead nodes whose removal failed (another user's files in sticky `/dev/shm`, or being removed right now).
    pub failed: usize,
    /// Why nothing was tried, if so: a process died during this step not long ago (see [`remove_dead_nodes`]),
    /// or its mark cannot be made.
    pub skipped: Option<String>,
}

/// How long after a process died while removing an instance's dead nodes the others skip that step.
pub const DEAD_NODE_RETRY: std::time::Duration = std::time::Duration::from_secs(600);

/// The file that marks the removal of `instance`'s dead nodes while it runs.
pub fn dead_node_mark(instance: &str) -> std::path::PathBuf {
    crate::root::IpcRoot::get().dir.join(format!("{instance}.removing-dead-nodes"))
}

/// Removes the resources of the dead nodes (processes killed with SIGKILL, or that died inside iceoryx2) that
/// are registered in no service but `names`' three (or in none): their subscriber, publisher and node slots,
/// their port tags and the data segments this user may unlink. A monitor killed and started again so finds its
/// predecessor's slots free. Dead nodes of other services are left to those services' own processes.
///
/// It walks this instance's services' management data and the dead nodes' connection segments, which other
/// users can damage, so a process may die in it (the publisher calls it right after creating its services
/// anew, clients at their start). The step is therefore marked by the file [`dead_node_mark`] in the runtime
/// folder while it runs: whoever finds a mark younger than [`DEAD_NODE_RETRY`] (the process that made it died)
/// skips the step and says why in [`DeadNodes::skipped`]; so does one that cannot make the mark (a client
/// without write access to the folder). A mark dated in the future counts as old.
pub fn remove_dead_nodes(names: &ServiceNames) -> DeadNodes {
    let mark = dead_node_mark(names.instance());
    if let Ok(meta) = std::fs::symlink_metadata(&mark) {
        if let Some(age) = meta.modified().ok().and_then(|m| m.elapsed().ok()).filter(|a| *a < DEAD_NODE_RETRY) {
            let why = format!(
                "a process died removing dead nodes {:.0} s ago ({} is left); tried again {} s after that",
                age.as_secs_f64(),
                mark.display(),
                DEAD_NODE_RETRY.as_secs()
            );
            return DeadNodes { skipped: Some(why), ..DeadNodes::default() };
        }
        let _ = std::fs::remove_file(&mark);
    }
    // A new file, never one that is there (a symbolic link a member of the folder's group put in its place).
    if let Err(e) = std::fs::OpenOptions::new().write(true).create_new(true).open(&mark) {
        return DeadNodes { skipped: Some(format!("cannot create {} ({e})", mark.display())), ..DeadNodes::default() };
    }
    let done = remove_dead_nodes_of(names);
    let _ = std::fs::remove_file(&mark);
    done
}

fn remove_dead_nodes_of(names: &ServiceNames) -> DeadNodes {
    use iceoryx2::node::NodeView as _;
    use iceoryx2::service::service_hash::ServiceHash;
    type Hasher = <ipc::Service as iceoryx2::service::Service>::ServiceNameHasher;
    let ours = [
        ServiceHash::new::<Hasher>(&names.state(), MessagingPattern::PublishSubscribe),
        ServiceHash::new::<Hasher>(&names.stats(), MessagingPattern::PublishSubscribe),
        ServiceHash::new::<Hasher>(&names.faults(), MessagingPattern::Event),
    ];
    // The services a node is registered in: one tag file `<prefix><service hash><suffix>` each in its folder,
    // all under the configuration the node itself was created with (which iceoryx2's removal uses).
    let only_ours = |id: u128, cfg: &Config| -> bool {
        let root = std::path::PathBuf::from(cfg.global.root_path().to_string());
        let folder = root.join(cfg.global.node.directory.to_string()).join(id.to_string());
        let (prefix, suffix) = (cfg.global.prefix.to_string(), cfg.global.node.service_tag_suffix.to_string());
        let Ok(entries) = std::fs::read_dir(folder) else { return false };
        entries.flatten().all(|e| {
            let file = e.file_name();
            let file = file.to_string_lossy();
            match file.strip_prefix(&prefix).and_then(|f| f.strip_suffix(&suffix)) {
                Some(hash) => ours.iter().any(|o| o.as_str() == hash),
                None => true,
            }
        })
    };
    let mut done = DeadNodes::default();
    let listed = Node::<ipc::Service>::list(crate::root::config(), |state| {
        if let NodeState::Dead(view) = state {
            // Without its details iceoryx2 would remove it under its global configuration, not the node's.
            let ours = view.details().as_ref().is_some_and(|d| only_ours(view.id().value(), d.config()));
            if !ours {
                done.foreign += 1;
            } else if view.blocking_remove_stale_resources(std::time::Duration::ZERO).is_ok() {
                done.removed += 1;
            } else {
                done.failed += 1;
            }
        }
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        tracing::warn!("listing the nodes to remove dead ones failed: {e:?}");
    }
    done
}

fn node_with(name: &str, config: &Config) -> Result<Node<ipc::Service>, IpcError> {
    let node_name = NodeName::new(name).map_err(|e| IpcError::ice(format!("node name {name:?}"), e))?;
    NodeBuilder::new()
        .config(config)
        .name(&node_name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| {
            let root = crate::root::IpcRoot::get().root.clone();
            let why = access_problem(&root).map_or_else(String::new, |p| format!(" ({p})"));
            IpcError::ice(format!("creating node {name:?}{why}"), e)
        })
}

/// Why this process cannot create its node files under the iceoryx2 root `root`, if it is the permissions
/// (the usual cause of iceoryx2's bare `InternalError`): `None` when the folder is there and writable, or not
/// there yet (iceoryx2 creates it).
pub fn access_problem(root: &std::path::Path) -> Option<String> {
    let nodes = root.join("nodes");
    // The group hint only where it is the permissions (not, e.g., a read-only file system).
    let hint = |e: &std::io::Error| match e.kind() {
        std::io::ErrorKind::PermissionDenied => {
            "; every tau process must run as the daemon's user or a member of its group, see docs/ipc.md, Permissions"
        }
        _ => "",
    };
    // The first folder on the way that exists and cannot be entered, or the nodes folder not writable.
    for dir in nodes.ancestors().collect::<Vec<_>>().into_iter().rev() {
        match std::fs::read_dir(dir) {
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return None,
            Err(e) => {
                return Some(format!(
                    "the iceoryx2 root {}: cannot open {}: {e}{}",
                    root.display(),
                    dir.display(),
                    hint(&e)
                ));
            }
        }
    }
    let probe = nodes.join(format!(".tau-access-probe-{}", std::process::id()));
    match std::fs::File::create(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            None
        }
        Err(e) => Some(format!(
            "the iceoryx2 root {}: cannot create files in {}: {e}{}",
            root.display(),
            nodes.display(),
            hint(&e)
        )),
    }
}

/// Nodes on this machine's iceoryx2 root: (alive, dead). Dead ones are processes that ended without cleaning
/// up (e.g. SIGKILL); [`remove_dead_nodes`] (each client's start, each publisher's creation of its services)
/// removes an instance's.
///
/// # Errors
/// [`IpcError::Iceoryx`] if the node list cannot be read.
pub fn node_census() -> Result<(usize, usize), IpcError> {
    let (mut alive, mut dead) = (0, 0);
    Node::<ipc::Service>::list(crate::root::config(), |state| {
        match state {
            NodeState::Alive(_) => alive += 1,
            NodeState::Dead(_) => dead += 1,
            _ => {}
        }
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::ice("listing nodes", e))?;
    Ok((alive, dead))
}

/// Starts a thread named `name` running `body`, and returns once `body` signals on its `ready` sender that
/// its services exist — or, if it ends first, its error.
///
/// # Errors
/// The thread could not be spawned, or `body` failed before it was ready.
pub(crate) fn spawn_ready<R: Send + 'static>(
    name: &str,
    body: impl FnOnce(&std::sync::mpsc::Sender<()>) -> Result<R, IpcError> + Send + 'static,
) -> Result<std::thread::JoinHandle<Result<R, IpcError>>, IpcError> {
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let thread = std::thread::Builder::new()
        .name(name.into())
        .spawn(move || body(&ready_tx))
        .map_err(|e| IpcError::ice(format!("spawning thread {name}"), e))?;
    match ready_rx.recv() {
        Ok(()) => Ok(thread),
        Err(_) => match thread.join() {
            Ok(Err(e)) => Err(e),
            _ => Err(IpcError::ice(format!("thread {name}"), "ended before its services existed")),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::access_problem;

    #[test]
    fn a_reachable_or_missing_root_is_no_problem_and_a_file_in_the_way_is_named() {
        let dir = std::env::temp_dir().join(format!("tau-ipc-access-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(access_problem(&dir.join("iceoryx2")), None, "not there yet: iceoryx2 creates it");
        std::fs::create_dir_all(dir.join("iceoryx2/nodes")).unwrap();
        assert_eq!(access_problem(&dir.join("iceoryx2")), None);
        assert_eq!(std::fs::read_dir(dir.join("iceoryx2/nodes")).unwrap().count(), 0, "the probe is removed");
        // A plain file where the nodes folder should be: named, without the group hint (not a permission problem).
        std::fs::remove_dir(dir.join("iceoryx2/nodes")).unwrap();
        std::fs::write(dir.join("iceoryx2/nodes"), b"").unwrap();
        let p = access_problem(&dir.join("iceoryx2")).expect("a problem");
        assert!(p.contains("cannot open") && p.contains("iceoryx2/nodes") && !p.contains("group"), "{p}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
