//! Logging set-up with tracing-subscriber: human format with colours on a terminal; under systemd (detected by
//! `JOURNAL_STREAM` or `INVOCATION_ID`) no ANSI codes and no timestamps (journald adds its own); plain text
//! with timestamps otherwise (pipes, files). `RUST_LOG` selects levels (default `info`).
//!
//! The real-time thread never logs (nothing on its path calls `tracing`); as a safety net the targets of the
//! real-time code (`taud::rt`, `tau_loop`) are switched off in the filter, which makes any stray event there a
//! no-op that neither formats nor allocates. Its statistics are logged by the supervisor thread.
//!
//! Not here: what is logged (the supervisor, `main`).

use std::io::IsTerminal;

use tracing_subscriber::EnvFilter;
use tracing_subscriber::filter::LevelFilter;

/// Where the log goes, which decides its format.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Output {
    /// An interactive terminal: colours, timestamps.
    Terminal,
    /// The journal (started by systemd): no colours, no timestamps.
    Journal,
    /// Anything else: no colours, timestamps.
    Plain,
}

impl Output {
    /// Decides from the environment and whether stderr is a terminal.
    pub fn detect() -> Output {
        Output::decide(
            std::env::var_os("JOURNAL_STREAM").is_some() || std::env::var_os("INVOCATION_ID").is_some(),
            std::io::stderr().is_terminal(),
        )
    }

    fn decide(under_systemd: bool, tty: bool) -> Output {
        match (under_systemd, tty) {
            (true, _) => Output::Journal,
            (false, true) => Output::Terminal,
            (false, false) => Output::Plain,
        }
    }
}

/// The filter: `RUST_LOG` (default `info`), with the real-time targets off.
pub fn filter() -> EnvFilter {
    let mut f = EnvFilter::builder().with_default_directive(LevelFilter::INFO.into()).from_env_lossy();
    for directive in ["taud::rt=off", "tau_loop=off"] {
        if let Ok(d) = directive.parse() {
            f = f.add_directive(d);
        }
    }
    f
}

/// Installs the global subscriber, writing to stderr.
pub fn init(output: Output) {
    let builder = tracing_subscriber::fmt().with_env_filter(filter()).with_writer(std::io::stderr).with_target(false);
    let result = match output {
        Output::Terminal => builder.with_ansi(true).try_init(),
        Output::Plain => builder.with_ansi(false).try_init(),
        Output::Journal => builder.with_ansi(false).without_time().try_init(),
    };
    // A subscriber already installed (tests) is fine.
    let _ = result;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn systemd_wins_over_a_terminal() {
        assert_eq!(Output::decide(true, true), Output::Journal);
        assert_eq!(Output::decide(true, false), Output::Journal);
        assert_eq!(Output::decide(false, true), Output::Terminal);
        assert_eq!(Output::decide(false, false), Output::Plain);
    }

    #[test]
    fn real_time_targets_are_off() {
        let f = filter().to_string();
        assert!(f.contains("taud::rt=off") && f.contains("tau_loop=off"), "{f}");
    }
}
