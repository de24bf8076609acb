//! The qemu command line of the HIL guest, and running it: console captured line by line with
//! arrival times, a host-side deadline, and the process killed whenever the run is abandoned.
//!
//! Not here: what the guest does (`initramfs` writes `/init`), or how a job is handed over and its
//! result read (`guest`).

use std::ffi::OsString;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::thread;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};

use super::exec::{ChildGuard, describe};
use super::initramfs::{HOST_TAG, MARK_JOB_EXIT, MARK_JOB_START, RESULTS_TAG};

/// The machine the guest runs on.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) struct Machine {
    pub(super) qemu: PathBuf,
    pub(super) kernel: PathBuf,
    pub(super) initramfs: PathBuf,
    pub(super) memory_mib: u32,
    pub(super) cpus: u32,
    /// Host folder exported read-only as the guest's chroot (`/` in practice).
    pub(super) host_root: PathBuf,
    /// Host folder exported read-write for results.
    pub(super) results_dir: PathBuf,
}

/// The kernel command line. `panic=-1` with qemu's `-no-reboot` turns a guest crash into the end
/// of the run instead of a hang.
pub(super) const KERNEL_CMDLINE: &str =
    "console=ttyS0 panic=-1 oops=panic loglevel=4 mitigations=off random.trust_cpu=on";

/// Escapes a value for qemu's `key=value,key=value` option syntax, where a comma is doubled.
pub(super) fn qemu_opt_value(path: &Path) -> String {
    path.to_string_lossy().replace(',', ",,")
}

/// The arguments to `qemu-system-x86_64` for `machine`.
pub(super) fn args(machine: &Machine) -> Vec<OsString> {
    let mut args: Vec<OsString> = Vec::new();
    let mut push = |a: &str| args.push(a.into());
    // Software emulation: -enable-kvm hangs on this machine kind (see shared/notes/vcan-in-a-vm.md).
    push("-accel");
    push("tcg");
    push("-cpu");
    push("max");
    push("-m");
    push(&format!("{}M", machine.memory_mib));
    push("-smp");
    push(&machine.cpus.to_string());
    push("-nographic");
    push("-monitor");
    push("none");
    push("-no-reboot");
    push("-nic");
    push("none");
    push("-kernel");
    push(&machine.kernel.to_string_lossy());
    push("-initrd");
    push(&machine.initramfs.to_string_lossy());
    push("-append");
    push(KERNEL_CMDLINE);
    push("-virtfs");
    push(&format!(
        "local,path={},mount_tag={HOST_TAG},security_model=none,readonly=on,multidevs=remap",
        qemu_opt_value(&machine.host_root)
    ));
    push("-virtfs");
    push(&format!(
        "local,path={},mount_tag={RESULTS_TAG},security_model=none,multidevs=remap",
        qemu_opt_value(&machine.results_dir)
    ));
    args
}

/// A console line without its `\r` and without terminal control sequences (SeaBIOS and the
/// kernel clear the screen: `ESC c`, `ESC [ ... letter`).
pub(super) fn clean_line(raw: &str) -> String {
    let mut out = String::with_capacity(raw.len());
    let mut chars = raw.chars();
    while let Some(c) = chars.next() {
        match c {
            // ESC c (reset) and other two-character sequences lose both characters; a CSI
            // sequence (ESC [) runs on to its final byte, '@' to '~'.
            '\u{1b}' => {
                if chars.next() == Some('[') {
                    for c in chars.by_ref() {
                        if ('@'..='~').contains(&c) {
                            break;
                        }
                    }
                }
            }
            '\r' => {}
            c if c.is_control() && c != '\t' => {}
            c => out.push(c),
        }
    }
    out
}

/// What a finished (or killed) qemu left behind.
pub(super) struct Console {
    /// Console lines, `\r` stripped, each with the time since qemu started.
    pub(super) lines: Vec<(Duration, String)>,
    /// qemu's own stderr (option errors, 9p warnings).
    pub(super) qemu_stderr: String,
    /// `None` when the deadline passed and qemu was killed.
    pub(super) status: Option<ExitStatus>,
    /// Time from spawning qemu to the `/init` line that starts the job.
    pub(super) boot_to_job: Option<Duration>,
    /// Time from spawning qemu to its exit.
    pub(super) total: Duration,
}

impl Console {
    pub(super) fn text(&self) -> String {
        self.lines.iter().map(|(_, line)| format!("{line}\n")).collect()
    }

    /// The last `n` lines, for error messages.
    pub(super) fn tail(&self, n: usize) -> String {
        let start = self.lines.len().saturating_sub(n);
        self.lines[start..].iter().map(|(_, line)| format!("    {line}\n")).collect()
    }
}

/// How much of the console is echoed to our stderr while the guest runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Echo {
    /// Nothing.
    Quiet,
    /// The job's own output, between `/init`'s start and exit lines.
    Job,
    /// Every console line, kernel messages included.
    All,
}

impl Echo {
    /// `TAU_HIL_ECHO=quiet|job|all`; `TAU_HIL_VERBOSE` (any value) means `all`; else `job`.
    pub fn from_env() -> Echo {
        let verbose = std::env::var_os("TAU_HIL_VERBOSE").is_some();
        Echo::parse(std::env::var("TAU_HIL_ECHO").ok().as_deref(), verbose)
    }

    fn parse(setting: Option<&str>, verbose: bool) -> Echo {
        match setting {
            Some("quiet") => Echo::Quiet,
            Some("all") => Echo::All,
            Some("job") => Echo::Job,
            _ if verbose => Echo::All,
            _ => Echo::Job,
        }
    }
}

/// Boots `machine`, waits at most `timeout` for it to power off, and returns its console.
pub(super) fn run(machine: &Machine, timeout: Duration, echo: Echo) -> Result<Console> {
    let mut cmd = Command::new(&machine.qemu);
    cmd.args(args(machine)).stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped());
    let line = describe(&cmd);
    let started = Instant::now();
    let child = cmd.spawn().with_context(|| {
        format!("could not start `{line}`: install Debian's qemu-system-x86 (hil::guest::prepare does)")
    })?;
    let mut guard = ChildGuard::new(child);
    let stdout = guard.child_mut().stdout.take().context("qemu stdout")?;
    let mut stderr = guard.child_mut().stderr.take().context("qemu stderr")?;

    let reader = thread::spawn(move || {
        let mut lines = Vec::new();
        let mut in_job = false;
        for raw in BufReader::new(stdout).split(b'\n') {
            let Ok(raw) = raw else { break };
            let text = clean_line(&String::from_utf8_lossy(&raw));
            let at = started.elapsed();
            let is_start = text.contains(MARK_JOB_START);
            let is_exit = text.contains(MARK_JOB_EXIT);
            if echo == Echo::All || (echo == Echo::Job && (in_job || is_start || is_exit)) {
                eprintln!("guest| {text}");
            }
            in_job = (in_job || is_start) && !is_exit;
            lines.push((at, text));
        }
        lines
    });
    let stderr_reader = thread::spawn(move || {
        let mut bytes = Vec::new();
        let _ = stderr.read_to_end(&mut bytes);
        String::from_utf8_lossy(&bytes).into_owned()
    });

    let status = guard.wait_until(started + timeout)?;
    let total = started.elapsed();
    // qemu is gone, so both pipes are at end of file and the readers finish.
    let lines = reader.join().unwrap_or_default();
    let qemu_stderr = stderr_reader.join().unwrap_or_default();
    let boot_to_job = lines.iter().find(|(_, l)| l.contains(MARK_JOB_START)).map(|(at, _)| *at);
    Ok(Console { lines, qemu_stderr, status, boot_to_job, total })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn machine() -> Machine {
        Machine {
            qemu: "/usr/bin/qemu-system-x86_64".into(),
            kernel: "/var/cache/tau-hil/k/vmlinuz".into(),
            initramfs: "/var/cache/tau-hil/k/initramfs-0123.cpio.gz".into(),
            memory_mib: 1024,
            cpus: 2,
            host_root: "/".into(),
            results_dir: "/work/target/hil,odd".into(),
        }
    }

    fn strings(args: &[OsString]) -> Vec<String> {
        args.iter().map(|a| a.to_string_lossy().into_owned()).collect()
    }

    /// The value after each occurrence of `flag`.
    fn values<'a>(args: &'a [String], flag: &str) -> Vec<&'a str> {
        args.windows(2).filter(|w| w[0] == flag).map(|w| w[1].as_str()).collect()
    }

    #[test]
    fn the_guest_uses_tcg_and_never_kvm() {
        let args = strings(&args(&machine()));
        assert_eq!(values(&args, "-accel"), ["tcg"]);
        assert!(!args.iter().any(|a| a.contains("kvm")), "{args:?}");
    }

    #[test]
    fn console_memory_and_exit_behaviour() {
        let args = strings(&args(&machine()));
        assert!(args.contains(&"-nographic".to_owned()));
        assert!(args.contains(&"-no-reboot".to_owned()));
        assert_eq!(values(&args, "-m"), ["1024M"]);
        assert_eq!(values(&args, "-smp"), ["2"]);
        assert_eq!(values(&args, "-monitor"), ["none"]);
        let cmdline = values(&args, "-append")[0];
        assert!(cmdline.contains("console=ttyS0") && cmdline.contains("panic=-1"), "{cmdline}");
        assert_eq!(values(&args, "-kernel"), ["/var/cache/tau-hil/k/vmlinuz"]);
        assert_eq!(values(&args, "-initrd"), ["/var/cache/tau-hil/k/initramfs-0123.cpio.gz"]);
    }

    #[test]
    fn host_root_is_shared_read_only_and_results_writable() {
        let args = strings(&args(&machine()));
        let shares = values(&args, "-virtfs");
        assert_eq!(
            shares,
            [
                "local,path=/,mount_tag=host,security_model=none,readonly=on,multidevs=remap",
                "local,path=/work/target/hil,,odd,mount_tag=results,security_model=none,multidevs=remap",
            ]
        );
    }

    #[test]
    fn console_lines_lose_control_sequences() {
        assert_eq!(
            clean_line("\u{1b}c\u{1b}[?7l\u{1b}[2J\u{1b}[0mSeaBIOS (version 1.16.2)\r"),
            "SeaBIOS (version 1.16.2)"
        );
        assert_eq!(clean_line("\u{1b}c\u{1b}[?7l\u{1b}[2Jtau-hil: job start"), "tau-hil: job start");
        assert_eq!(clean_line("a\tb"), "a\tb");
        assert_eq!(clean_line("trailing escape \u{1b}"), "trailing escape ");
    }

    #[test]
    fn echo_setting() {
        assert_eq!(Echo::parse(None, false), Echo::Job);
        assert_eq!(Echo::parse(None, true), Echo::All);
        assert_eq!(Echo::parse(Some("quiet"), true), Echo::Quiet);
        assert_eq!(Echo::parse(Some("all"), false), Echo::All);
        assert_eq!(Echo::parse(Some("bogus"), false), Echo::Job);
    }

    #[test]
    fn console_tail() {
        let console = Console {
            lines: (0..5).map(|i| (Duration::from_millis(i), format!("l{i}"))).collect(),
            qemu_stderr: String::new(),
            status: None,
            boot_to_job: None,
            total: Duration::ZERO,
        };
        assert_eq!(console.tail(2), "    l3\n    l4\n");
        assert_eq!(console.tail(10).lines().count(), 5);
        assert_eq!(console.text(), "l0\nl1\nl2\nl3\nl4\n");
    }
}
