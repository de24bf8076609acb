//! The gateway: the public iceoryx2 services (`<instance>/state`, `/stats`, `/faults`) live in a child process,
//! so that the real-time process maps no shared memory at all. iceoryx2's segments are in `/dev/shm`, and with
//! the `multi-user` build any local user can open and scribble on them; the gateway may crash on what it reads
//! there, the loop does not notice.
//!
//! ```text
//!  taud (the RT process)                                   taud --gateway-fd 3 (child, same user)
//!  taud-rt ─ring─► taud-gateway: tap → supervisor          ChannelSource ─► tau_ipc publisher ─► /dev/shm
//!                                 State ─socketpair────►   (SOCK_SEQPACKET, inherited: no name, no file)
//!                                 counts ◄─────────────    every 100 ms: published, failed, events, stats
//! ```
//!
//! The `taud-gateway` thread (non-real-time) drains the loop's ring (the supervisor's tap first, as before), sends
//! each state without blocking (a full socket or a gateway that is down drops and counts), watches the child,
//! and starts it again after it died, with a back-off of 0.2 s doubling to 5 s (reset after 10 s of good
//! running). On stop it closes its end; the gateway drains, removes its services cleanly and exits.
//!
//! The child ignores SIGINT and SIGTERM (a Ctrl-C in a terminal reaches the whole process group; the daemon
//! decides when the gateway ends), asks the kernel for SIGKILL if the daemon dies, and ends on EOF.
//!
//! Not here: the services (`tau-ipc`), commands (a Unix socket in the daemon's process: `ipc.rs`), the
//! telemetry → state mapping (`bridge.rs`).

use std::os::fd::{AsRawFd, OwnedFd, RawFd};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use nix::sys::socket::{AddressFamily, MsgFlags, SockFlag, SockType, recv, send, socketpair};
use tau_ipc::state::{PHASES, flags};
use tau_ipc::{PhaseSummary, PublisherReport, PublisherSettings, ServiceNames, State, StateSource};
use tau_loop::Telemetry;
use tau_loop::ring::{Consumer, Producer};
use tau_loop::{Phase, Timing};

use crate::bridge::{phase_summaries, state_from_telemetry};

/// The child's end of the socket pair, as the child sees it.
pub const GATEWAY_FD: i32 = 3;
/// How often the gateway reports its counts.
const REPORT_EVERY: Duration = Duration::from_millis(100);
/// Back-off before the first restart, and its ceiling.
const RESTART_MIN: Duration = Duration::from_millis(200);
const RESTART_MAX: Duration = Duration::from_secs(5);
/// A gateway that ran this long resets the back-off.
const HEALTHY_AFTER: Duration = Duration::from_secs(10);
/// A gateway that neither reports nor handles the states it is sent for this long is stuck (e.g. spinning on a
/// corrupted segment) and is killed and started again.
const HUNG_AFTER: Duration = Duration::from_secs(3);
/// How long a stopping gateway may take to drain and exit before it is killed.
const STOP_GRACE: Duration = Duration::from_secs(2);

/// Message tags on the socket pair (the first byte; the payload follows at byte 8).
mod tag {
    pub const STATE: u8 = 1;
    pub const REPORT: u8 = 2;
}
const HEADER: usize = 8;
const STATE_MSG: usize = HEADER + size_of::<State>();
const REPORT_MSG: usize = HEADER + 4 * 8;

/// How the gateway runs.
#[derive(Clone, Debug)]
pub struct GatewaySettings {
    /// The IPC instance.
    pub instance: String,
    /// The executable to start as the gateway (`/proc/self/exe`: this very binary, even if replaced on disk).
    pub exe: std::path::PathBuf,
}

impl GatewaySettings {
    /// The gateway of `instance`, this binary.
    pub fn new(instance: &str) -> GatewaySettings {
        GatewaySettings { instance: instance.to_string(), exe: "/proc/self/exe".into() }
    }
}

/// What the gateway did over the run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GatewayReport {
    /// The gateways' own counts, summed over their lives (published, failed, fault events, statistics).
    pub publisher: PublisherReport,
    /// States handed to a gateway.
    pub sent: u64,
    /// States not handed on: no gateway running, or its socket full.
    pub dropped: u64,
    /// Gateways started.
    pub starts: u64,
    /// Gateways that ended while the daemon ran (crashed, killed).
    pub deaths: u64,
    /// Records the loop dropped because the ring was full.
    pub ring_dropped: u64,
}

/// The running `taud-gateway` thread.
pub struct GatewayHandle {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<GatewayReport>,
}

impl GatewayHandle {
    /// Stops the thread after a final drain of the ring (call after the loop thread returned), then the child.
    pub fn stop(self) -> GatewayReport {
        self.stop.store(true, Ordering::Release);
        self.thread.join().unwrap_or_else(|_| {
            tracing::warn!("the gateway thread panicked");
            GatewayReport::default()
        })
    }
}

struct Running {
    child: Child,
    fd: OwnedFd,
    since: Instant,
    /// Its latest report (its counts since it started).
    counts: PublisherReport,
    /// States handed to it.
    sent: u64,
    /// When a report last showed it handling states (or it started), and how many it had been sent then.
    progress_at: Instant,
    sent_at_progress: u64,
    /// When its last report came.
    report_at: Instant,
}

impl Running {
    fn reported(&mut self, r: PublisherReport) {
        let now = Instant::now();
        if r.published + r.publish_failed != self.counts.published + self.counts.publish_failed {
            (self.progress_at, self.sent_at_progress) = (now, self.sent);
        }
        self.counts = r;
        self.report_at = now;
    }

    /// Alive but stuck: no report, or states waiting and none handled, for [`HUNG_AFTER`].
    fn hung(&self) -> bool {
        self.report_at.elapsed() > HUNG_AFTER
            || (self.sent > self.sent_at_progress && self.progress_at.elapsed() > HUNG_AFTER)
    }
}

/// Starts the `taud-gateway` thread: `rx` is the loop's ring, `tap` the supervisor's copy.
///
/// # Errors
/// The thread could not be spawned.
pub fn spawn(
    rx: Consumer<Telemetry>,
    tap: Producer<Telemetry>,
    settings: GatewaySettings,
) -> std::io::Result<GatewayHandle> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = Arc::clone(&stop);
    let thread = std::thread::Builder::new().name("taud-gateway".into()).spawn(move || run(rx, tap, &settings, &s))?;
    Ok(GatewayHandle { stop, thread })
}

fn add(total: &mut PublisherReport, r: &PublisherReport) {
    total.published += r.published;
    total.publish_failed += r.publish_failed;
    total.fault_events += r.fault_events;
    total.stats_published += r.stats_published;
}

fn start(settings: &GatewaySettings) -> std::io::Result<Running> {
    let flags = SockFlag::SOCK_CLOEXEC | SockFlag::SOCK_NONBLOCK;
    let (ours, theirs) = socketpair(AddressFamily::Unix, SockType::SeqPacket, None, flags)?;
    // The child's end at a known number, without CLOEXEC, only for the spawn (only this thread spawns).
    let fd3 = nix::unistd::dup(&theirs)?;
    let mut cmd = Command::new(&settings.exe);
    std::os::unix::process::CommandExt::arg0(&mut cmd, "taud-gateway");
    cmd.arg("--gateway-fd")
        .arg(fd3.as_raw_fd().to_string())
        .arg("--gateway-parent")
        .arg(std::process::id().to_string())
        .arg("--ipc-instance")
        .arg(&settings.instance)
        .stdin(Stdio::null());
    nix::fcntl::fcntl(&fd3, nix::fcntl::FcntlArg::F_SETFD(nix::fcntl::FdFlag::empty()))?;
    let child = cmd.spawn();
    drop(fd3);
    drop(theirs);
    let now = Instant::now();
    Ok(Running {
        child: child?,
        fd: ours,
        since: now,
        counts: PublisherReport::default(),
        sent: 0,
        progress_at: now,
        sent_at_progress: 0,
        report_at: now,
    })
}

fn run(
    mut rx: Consumer<Telemetry>,
    mut tap: Producer<Telemetry>,
    settings: &GatewaySettings,
    stop: &AtomicBool,
) -> GatewayReport {
    let mut report = GatewayReport::default();
    let mut gw: Option<Running> = None;
    let mut backoff = RESTART_MIN;
    let mut next_start = Instant::now();
    let mut msg = [0u8; STATE_MSG];
    let mut inbox = [0u8; 64];
    loop {
        let stopping = stop.load(Ordering::Acquire);
        // Start (again) when due.
        if gw.is_none() && !stopping && Instant::now() >= next_start {
            match start(settings) {
                Ok(r) => {
                    report.starts += 1;
                    if report.starts > 1 {
                        tracing::info!("gateway started again (pid {}, start {})", r.child.id(), report.starts);
                    }
                    gw = Some(r);
                }
                Err(e) => {
                    tracing::warn!("the gateway could not be started: {e}; again in {backoff:?}");
                    next_start = Instant::now() + backoff;
                    backoff = (backoff * 2).min(RESTART_MAX);
                }
            }
        }
        // The ring: the supervisor's tap, then the gateway.
        let mut broken = false;
        while let Some(r) = rx.pop() {
            tap.push(r);
            let Some(g) = &mut gw else {
                report.dropped += 1;
                continue;
            };
            let mut state = state_from_telemetry(&r);
            state.ring_dropped = rx.dropped();
            msg[0] = tag::STATE;
            msg[HEADER..].copy_from_slice(tau_ipc::wire::bytes(&state));
            match send(g.fd.as_raw_fd(), &msg, MsgFlags::MSG_DONTWAIT | MsgFlags::MSG_NOSIGNAL) {
                Ok(_) => {
                    report.sent += 1;
                    g.sent += 1;
                }
                Err(nix::errno::Errno::EAGAIN) => report.dropped += 1,
                Err(_) => {
                    report.dropped += 1;
                    broken = true;
                }
            }
        }
        // Its reports, and whether it still lives.
        if let Some(g) = &mut gw {
            loop {
                match recv(g.fd.as_raw_fd(), &mut inbox, MsgFlags::MSG_DONTWAIT) {
                    Ok(0) => {
                        broken = true;
                        break;
                    }
                    Ok(n) if n == REPORT_MSG && inbox[0] == tag::REPORT => g.reported(decode_report(&inbox[HEADER..n])),
                    Ok(_) => {}
                    Err(nix::errno::Errno::EAGAIN) => break,
                    Err(nix::errno::Errno::EINTR) => {}
                    Err(_) => {
                        broken = true;
                        break;
                    }
                }
            }
            let exited = matches!(g.child.try_wait(), Ok(Some(_)));
            let hung = !exited && g.hung();
            if hung {
                tracing::warn!(
                    "the gateway (pid {}) is stuck: no progress for {HUNG_AFTER:?}; killing it",
                    g.child.id()
                );
            }
            if (broken || exited || hung)
                && let Some(mut dead) = gw.take()
            {
                let _ = dead.child.kill();
                let status = dead.child.wait().map_or_else(|e| e.to_string(), |s| s.to_string());
                add(&mut report.publisher, &dead.counts);
                if !stopping {
                    report.deaths += 1;
                    if dead.since.elapsed() >= HEALTHY_AFTER {
                        backoff = RESTART_MIN;
                    }
                    tracing::warn!(
                        "the gateway (pid {}) ended ({status}) after {:.1} s: the loop runs on, monitors see no state \
                         until it is back in {backoff:?}",
                        dead.child.id(),
                        dead.since.elapsed().as_secs_f64()
                    );
                    next_start = Instant::now() + backoff;
                    backoff = (backoff * 2).min(RESTART_MAX);
                }
            }
        }
        if stopping && rx.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    if let Some(g) = gw.take() {
        finish(g, &mut report);
    }
    report.ring_dropped = rx.dropped();
    report
}

/// Closes the daemon's end so that the gateway drains and exits; kills it after [`STOP_GRACE`].
fn finish(mut g: Running, report: &mut GatewayReport) {
    let _ = nix::sys::socket::shutdown(g.fd.as_raw_fd(), nix::sys::socket::Shutdown::Write);
    let deadline = Instant::now() + STOP_GRACE;
    let mut inbox = [0u8; 64];
    loop {
        match recv(g.fd.as_raw_fd(), &mut inbox, MsgFlags::MSG_DONTWAIT) {
            Ok(n) if n == REPORT_MSG && inbox[0] == tag::REPORT => g.counts = decode_report(&inbox[HEADER..n]),
            Ok(_) | Err(nix::errno::Errno::EAGAIN | nix::errno::Errno::EINTR) => {}
            Err(_) => {}
        }
        if let Ok(Some(_)) = g.child.try_wait() {
            break;
        }
        if Instant::now() >= deadline {
            tracing::warn!("the gateway did not exit within {STOP_GRACE:?}; killed");
            let _ = g.child.kill();
            let _ = g.child.wait();
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    // A last report may have arrived just before it exited.
    while let Ok(n) = recv(g.fd.as_raw_fd(), &mut inbox, MsgFlags::MSG_DONTWAIT) {
        if n == 0 {
            break;
        }
        if n == REPORT_MSG && inbox[0] == tag::REPORT {
            g.counts = decode_report(&inbox[HEADER..n]);
        }
    }
    add(&mut report.publisher, &g.counts);
}

fn encode_report(r: &PublisherReport) -> [u8; REPORT_MSG] {
    let mut m = [0u8; REPORT_MSG];
    m[0] = tag::REPORT;
    for (i, v) in [r.published, r.publish_failed, r.fault_events, r.stats_published].into_iter().enumerate() {
        m[HEADER + 8 * i..HEADER + 8 * (i + 1)].copy_from_slice(&v.to_le_bytes());
    }
    m
}

fn decode_report(b: &[u8]) -> PublisherReport {
    let v = |i: usize| u64::from_le_bytes(b[8 * i..8 * (i + 1)].try_into().unwrap_or([0; 8]));
    PublisherReport {
        published: v(0),
        publish_failed: v(1),
        ring_dropped: 0,
        fault_events: v(2),
        stats_published: v(3),
    }
}

/// The gateway's source: states from the daemon's socket. Never blocks; EOF (the daemon closed its end or
/// died) is remembered.
pub struct ChannelSource {
    fd: RawFd,
    eof: Arc<AtomicBool>,
    dropped: u64,
    window: Timing,
    buf: Box<[u8; STATE_MSG + 1]>,
}

impl ChannelSource {
    /// Reads `fd`; `eof` is set when the daemon's end is closed.
    pub fn new(fd: RawFd, eof: Arc<AtomicBool>) -> ChannelSource {
        ChannelSource { fd, eof, dropped: 0, window: Timing::new(), buf: Box::new([0; STATE_MSG + 1]) }
    }
}

impl StateSource for ChannelSource {
    fn pop(&mut self) -> Option<State> {
        loop {
            match recv(self.fd, &mut self.buf[..], MsgFlags::MSG_DONTWAIT) {
                Ok(0) => {
                    self.eof.store(true, Ordering::Release);
                    return None;
                }
                Ok(n) if n == STATE_MSG && self.buf[0] == tag::STATE => {
                    let s: State = tau_ipc::wire::from_bytes(&self.buf[HEADER..n])?;
                    self.dropped = s.ring_dropped;
                    let ran = s.flags & flags::CYCLE_FN_RAN != 0;
                    self.window.record_cycle(&s.phase_ns, ran);
                    return Some(s);
                }
                Ok(_) => {} // not a state: skipped
                Err(nix::errno::Errno::EINTR) => {}
                Err(nix::errno::Errno::EAGAIN) => return None,
                Err(_) => {
                    self.eof.store(true, Ordering::Release);
                    return None;
                }
            }
        }
    }

    fn dropped(&self) -> u64 {
        self.dropped
    }

    fn take_phase_summaries(&mut self) -> [PhaseSummary; PHASES] {
        phase_summaries(&mut self.window)
    }
}

const _: () = assert!(PHASES == Phase::COUNT);

/// The gateway process's main (`taud --gateway-fd N --gateway-parent PID --ipc-instance I`): publishes what
/// arrives on fd `fd` until the daemon closes it. Returns the exit code.
pub fn main(fd: i32, parent: u32, instance: &str) -> i32 {
    // Blocked before any thread starts (every thread inherits the mask): SIGINT/SIGTERM stay pending.
    if let Err(e) = crate::sys::block_termination_signals() {
        tracing::warn!("gateway: cannot block SIGINT/SIGTERM: {e}");
    }
    if let Err(e) = nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGKILL) {
        tracing::warn!("gateway: no parent-death signal: {e}");
    }
    if u32::try_from(nix::unistd::getppid().as_raw()).ok() != Some(parent) {
        tracing::error!("gateway: the daemon (pid {parent}) is gone already");
        return 1;
    }
    let is_socket =
        std::fs::read_link(format!("/proc/self/fd/{fd}")).is_ok_and(|l| l.to_string_lossy().starts_with("socket:"));
    if fd < GATEWAY_FD || !is_socket {
        tracing::error!("gateway: fd {fd} is not a socket inherited from the daemon (this mode is the daemon's own)");
        return 2;
    }
    let names = match ServiceNames::new(instance) {
        Ok(n) => n,
        Err(e) => {
            tracing::error!("gateway: {e}");
            return 2;
        }
    };
    let eof = Arc::new(AtomicBool::new(false));
    let source = ChannelSource::new(fd, Arc::clone(&eof));
    let mut settings = PublisherSettings::new(names);
    settings.node_name = format!("{instance}-gateway");
    let publisher = match tau_ipc::publisher::spawn(source, settings) {
        Ok(p) => p,
        Err(e) => {
            tracing::error!("gateway: {e}");
            return 1;
        }
    };
    let mut last = Instant::now();
    while !eof.load(Ordering::Acquire) {
        if !publisher.is_running() {
            // It failed (e.g. its services could not be created again): end, so that the daemon starts a new
            // gateway, rather than take states and publish none until the daemon finds this one stuck.
            let e = publisher.stop().err().map_or_else(|| "ended".to_string(), |e| e.to_string());
            tracing::error!("gateway: the publisher stopped: {e}");
            return 1;
        }
        std::thread::sleep(Duration::from_millis(10));
        if last.elapsed() >= REPORT_EVERY {
            last = Instant::now();
            let m = encode_report(&publisher.report());
            let _ = send(fd, &m, MsgFlags::MSG_DONTWAIT | MsgFlags::MSG_NOSIGNAL);
        }
    }
    let r = publisher.stop().unwrap_or_else(|e| {
        tracing::warn!("gateway: {e}");
        PublisherReport::default()
    });
    let _ = send(fd, &encode_report(&r), MsgFlags::MSG_DONTWAIT | MsgFlags::MSG_NOSIGNAL);
    0
}
