//! External commands with a deadline: stdin closed (or fed from memory), output captured, the child
//! killed when the deadline passes or when its guard is dropped, and errors that name the command.
//!
//! Not here: what the commands are (see `apt`, `initramfs`, `qemu`), or long-running guests, which
//! use [`ChildGuard`] directly so they can read the console while it runs.

use std::fmt::Write as _;
use std::fs::File;
use std::io::{Read, Write};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::thread;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};

/// How many lines of a failed command's stderr go into its error message.
const STDERR_TAIL_LINES: usize = 20;

/// A child process that is killed (and reaped) when this guard is dropped, unless it was waited for.
pub(super) struct ChildGuard {
    child: Option<Child>,
}

impl ChildGuard {
    pub(super) fn new(child: Child) -> ChildGuard {
        ChildGuard { child: Some(child) }
    }

    pub(super) fn child_mut(&mut self) -> &mut Child {
        self.child.as_mut().expect("child is present until the guard is consumed or dropped")
    }

    /// Waits until the child exits or `deadline` passes. `Ok(None)` means the deadline passed; the
    /// child is then killed and reaped before returning.
    pub(super) fn wait_until(&mut self, deadline: Instant) -> Result<Option<ExitStatus>> {
        let mut nap = Duration::from_millis(1);
        loop {
            if let Some(status) = self.child_mut().try_wait().context("waiting for a child process")? {
                self.child = None;
                return Ok(Some(status));
            }
            let now = Instant::now();
            if now >= deadline {
                self.kill();
                return Ok(None);
            }
            thread::sleep(nap.min(deadline - now));
            nap = (nap * 2).min(Duration::from_millis(50));
        }
    }

    /// Kills and reaps the child; a child that already exited is only reaped.
    pub(super) fn kill(&mut self) {
        if let Some(mut child) = self.child.take() {
            // Either call can fail only if the child is already gone, which is what we want.
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        self.kill();
    }
}

/// The captured result of a finished command.
pub(super) struct Finished {
    pub(super) status: ExitStatus,
    pub(super) stdout: Vec<u8>,
    pub(super) stderr: Vec<u8>,
}

impl Finished {
    pub(super) fn stdout_text(&self) -> String {
        String::from_utf8_lossy(&self.stdout).into_owned()
    }
}

/// One external command: a `Command` plus its deadline and where its stdin and stdout go.
pub(super) struct Exec {
    cmd: Command,
    timeout: Duration,
    stdin: Option<Vec<u8>>,
    stdout_file: Option<File>,
}

impl Exec {
    pub(super) fn new(program: &str, timeout: Duration) -> Exec {
        Exec { cmd: Command::new(program), timeout, stdin: None, stdout_file: None }
    }

    pub(super) fn arg(mut self, arg: impl AsRef<std::ffi::OsStr>) -> Exec {
        self.cmd.arg(arg);
        self
    }

    pub(super) fn args<I, S>(mut self, args: I) -> Exec
    where
        I: IntoIterator<Item = S>,
        S: AsRef<std::ffi::OsStr>,
    {
        self.cmd.args(args);
        self
    }

    pub(super) fn env(mut self, key: &str, value: &str) -> Exec {
        self.cmd.env(key, value);
        self
    }

    pub(super) fn current_dir(mut self, dir: &std::path::Path) -> Exec {
        self.cmd.current_dir(dir);
        self
    }

    /// Feeds `bytes` to the command's stdin, then closes it. Without this, stdin is `/dev/null`.
    pub(super) fn stdin_bytes(mut self, bytes: Vec<u8>) -> Exec {
        self.stdin = Some(bytes);
        self
    }

    /// Sends stdout to `file` instead of capturing it.
    pub(super) fn stdout_file(mut self, file: File) -> Exec {
        self.stdout_file = Some(file);
        self
    }

    /// Runs the command and fails unless it exits with status 0.
    pub(super) fn run(self) -> Result<Finished> {
        let line = describe(&self.cmd);
        let finished = self.run_unchecked()?;
        if !finished.status.success() {
            bail!("`{line}` failed ({}){}", finished.status, stderr_tail(&finished.stderr));
        }
        Ok(finished)
    }

    /// Runs the command; a non-zero exit is returned, not an error. Failing to start it, or it
    /// outliving its deadline, is an error.
    pub(super) fn run_unchecked(mut self) -> Result<Finished> {
        let line = describe(&self.cmd);
        self.cmd.stdin(if self.stdin.is_some() { Stdio::piped() } else { Stdio::null() });
        match self.stdout_file.take() {
            Some(file) => self.cmd.stdout(Stdio::from(file)),
            None => self.cmd.stdout(Stdio::piped()),
        };
        self.cmd.stderr(Stdio::piped());
        let program = self.cmd.get_program().to_string_lossy().into_owned();
        let child = self
            .cmd
            .spawn()
            .with_context(|| format!("could not start `{program}` (for `{line}`): is it installed and on PATH?"))?;
        let mut guard = ChildGuard::new(child);

        let feeder = self.stdin.take().and_then(|bytes| {
            let mut pipe = guard.child_mut().stdin.take()?;
            // A write error means the child closed its stdin early; its exit status tells the rest.
            Some(thread::spawn(move || {
                let _ = pipe.write_all(&bytes);
            }))
        });
        let stdout_reader = guard.child_mut().stdout.take().map(spawn_reader);
        let stderr_reader = guard.child_mut().stderr.take().map(spawn_reader);

        let deadline = Instant::now() + self.timeout;
        let status = guard.wait_until(deadline)?;
        if let Some(feeder) = feeder {
            let _ = feeder.join();
        }
        let stdout = stdout_reader.map(join_reader).unwrap_or_default();
        let stderr = stderr_reader.map(join_reader).unwrap_or_default();
        match status {
            Some(status) => Ok(Finished { status, stdout, stderr }),
            None => bail!(
                "`{line}` did not finish within {} s and was killed{}",
                self.timeout.as_secs(),
                stderr_tail(&stderr)
            ),
        }
    }
}

fn spawn_reader(mut pipe: impl Read + Send + 'static) -> thread::JoinHandle<Vec<u8>> {
    thread::spawn(move || {
        let mut bytes = Vec::new();
        // A read error ends the capture; whatever arrived before it is kept.
        let _ = pipe.read_to_end(&mut bytes);
        bytes
    })
}

fn join_reader(handle: thread::JoinHandle<Vec<u8>>) -> Vec<u8> {
    handle.join().unwrap_or_default()
}

/// The last lines of a command's stderr, formatted to be appended to an error message.
fn stderr_tail(stderr: &[u8]) -> String {
    let text = String::from_utf8_lossy(stderr);
    let lines: Vec<&str> = text.lines().filter(|line| !line.trim().is_empty()).collect();
    if lines.is_empty() {
        return String::new();
    }
    let start = lines.len().saturating_sub(STDERR_TAIL_LINES);
    let mut out = String::from("; its stderr ends with:");
    for line in &lines[start..] {
        let _ = write!(out, "\n    {line}");
    }
    out
}

/// The command as a shell-like line, for messages.
pub(super) fn describe(cmd: &Command) -> String {
    let mut line = shell_quote(&cmd.get_program().to_string_lossy());
    for arg in cmd.get_args() {
        line.push(' ');
        line.push_str(&shell_quote(&arg.to_string_lossy()));
    }
    line
}

/// Quotes `word` for a POSIX shell: unchanged if it is made of safe characters only, else in single
/// quotes with embedded single quotes spelled `'\''`.
pub fn shell_quote(word: &str) -> String {
    let safe = !word.is_empty() && word.bytes().all(|b| b.is_ascii_alphanumeric() || b"-_./=:,+@%".contains(&b));
    if safe { word.to_owned() } else { format!("'{}'", word.replace('\'', r"'\''")) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_quote(word: &str, expected: &str) {
        assert_eq!(shell_quote(word), expected, "quoting {word:?}");
    }

    #[test]
    fn quoting() {
        check_quote("vcan0", "vcan0");
        check_quote("/work/target-hil/debug/taud", "/work/target-hil/debug/taud");
        check_quote("", "''");
        check_quote("a b", "'a b'");
        check_quote("it's", r"'it'\''s'");
        check_quote("$HOME", "'$HOME'");
    }

    #[test]
    fn stderr_tail_keeps_the_last_lines() {
        let many: String = (0..30).map(|i| format!("line {i}\n")).collect();
        let tail = stderr_tail(many.as_bytes());
        assert!(tail.contains("line 29"));
        assert!(tail.contains("line 10"));
        assert!(!tail.contains("line 9\n"));
        assert_eq!(stderr_tail(b"\n  \n"), "");
    }

    #[test]
    fn a_command_that_outlives_its_deadline_is_killed() {
        let started = Instant::now();
        let err = Exec::new("sleep", Duration::from_millis(200)).arg("30").run().err();
        assert!(started.elapsed() < Duration::from_secs(10));
        let message = format!("{:#}", err.expect("sleep 30 must time out"));
        assert!(message.contains("did not finish"), "{message}");
    }

    #[test]
    fn stdin_is_fed_and_stdout_captured() {
        let done = Exec::new("cat", Duration::from_secs(10)).stdin_bytes(b"hello\n".to_vec()).run().unwrap();
        assert_eq!(done.stdout_text(), "hello\n");
    }

    #[test]
    fn a_missing_program_is_a_clear_error() {
        let err = Exec::new("/nonexistent/tool", Duration::from_secs(1)).run().err().unwrap();
        assert!(format!("{err:#}").contains("is it installed"));
    }
}
