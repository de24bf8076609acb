//! `cargo xtask hil-smoke`: proves the guest path end to end. It prepares the image, boots it, and
//! in the guest sends a classic CAN and a CAN FD frame on `vcan0` while `candump` logs them to the
//! results share, and runs this very (host-built) xtask binary to probe the guest from Rust.
//!
//! Not here: the harness itself (`guest`), or tests of the daemon (the future `cargo xtask hil`).

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};

use super::guest::{self, GuestJob, shell_quote};
use super::initramfs::MARK_JOB_EXIT;

/// The frames the smoke job sends, as `cansend` takes them and `candump -L` logs them.
const CLASSIC_FRAME: &str = "123#0102030405060708";
/// CAN FD: `##` then the flags nibble (1 = bit-rate switch), then 16 data bytes.
const FD_FRAME: &str = "123##100112233445566778899AABBCCDDEEFF";

/// ARPHRD_CAN, the link type of a CAN interface in `/sys/class/net/*/type`.
const ARPHRD_CAN: &str = "280";

const SMOKE_TIMEOUT: Duration = Duration::from_secs(180);

/// Entry point of `cargo xtask hil-smoke [--in-guest PROBE_FILE]`.
pub fn main(args: &[String]) -> Result<()> {
    match args {
        [] => smoke(),
        [flag, out] if flag == "--in-guest" => probe(Path::new(out)),
        _ => bail!("usage: cargo xtask hil-smoke"),
    }
}

fn smoke() -> Result<()> {
    let started = Instant::now();
    let cache_dir = guest::default_cache_dir();
    let image = guest::prepare(&cache_dir)?;
    let prepared = started.elapsed();

    let exe = std::env::current_exe().context("locating the xtask binary")?;
    // When cargo rebuilt xtask while this process runs (as `cargo xtask test` does), /proc/self/exe names the
    // old inode "… (deleted)"; the file at the path itself is the rebuilt binary, equally usable in the guest.
    let exe = std::path::PathBuf::from(exe.to_string_lossy().trim_end_matches(" (deleted)"));
    let target_dir = exe
        .parent()
        .and_then(Path::parent)
        .with_context(|| format!("{} is not in a cargo target folder", exe.display()))?;
    let results_dir = target_dir.join("hil-smoke");
    if results_dir.exists() {
        fs::remove_dir_all(&results_dir).with_context(|| format!("clearing {}", results_dir.display()))?;
    }

    let mut job = GuestJob::new(smoke_script(&exe), SMOKE_TIMEOUT, &results_dir);
    job.workdir = workspace_root();
    let outcome = guest::run(&image, job)?;
    if outcome.exit_code != 0 {
        bail!(
            "the smoke job exited with {}; see {}",
            outcome.exit_code,
            outcome.results_dir.join("console.log").display()
        );
    }
    if !outcome.console_log.contains(&format!("{MARK_JOB_EXIT}0")) {
        bail!("the console log lacks /init's job exit line; see {}", outcome.results_dir.join("console.log").display());
    }

    let candump_path = outcome.results_dir.join("candump.log");
    let candump = fs::read_to_string(&candump_path).with_context(|| format!("reading {}", candump_path.display()))?;
    check_candump(&candump).map_err(|e| anyhow::anyhow!("{}: {e}", candump_path.display()))?;
    let probe_path = outcome.results_dir.join("probe.txt");
    let probe = fs::read_to_string(&probe_path).with_context(|| format!("reading {}", probe_path.display()))?;
    check_probe(&parse_probe(&probe), &image.kernel_release)
        .map_err(|e| anyhow::anyhow!("{}: {e}", probe_path.display()))?;

    report(&image, prepared, &outcome, started.elapsed());
    Ok(())
}

#[allow(clippy::print_stdout, reason = "the summary is this command's output")]
fn report(image: &guest::GuestImage, prepared: Duration, outcome: &guest::GuestOutcome, whole: Duration) {
    let secs = |d: Duration| format!("{:.1} s", d.as_secs_f64());
    println!("hil-smoke: OK");
    println!("  kernel        {} {} ({})", image.kernel_package, image.kernel_version, image.kernel_release);
    println!("  initramfs     {}", image.initramfs.display());
    println!("  prepare       {}", secs(prepared));
    match outcome.boot_to_job {
        Some(boot) => println!("  boot to job   {}", secs(boot)),
        None => println!("  boot to job   (no start line seen)"),
    }
    println!("  guest total   {}", secs(outcome.total));
    println!("  whole run     {}", secs(whole));
    println!("  results       {}", outcome.results_dir.display());
}

/// The workspace root, where the smoke job starts (any folder visible in the guest would do).
fn workspace_root() -> PathBuf {
    let manifest_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    manifest_dir.parent().unwrap_or(manifest_dir).to_path_buf()
}

/// The guest side of the smoke test. `exe` is a host-built Rust binary (this xtask) that the guest
/// runs from the read-only share; a cargo test binary is passed the same way, by its host path.
fn smoke_script(exe: &Path) -> String {
    format!(
        r#"set -eu
R="$TAU_HIL_RESULTS"
echo "guest kernel $(uname -r), in $(pwd)"
ip -details link show vcan0
/bin/true
candump -L -n 2 vcan0 >"$R/candump.log" &
dump=$!
# cansend must not run before candump has bound its socket.
i=0
until ls -l /proc/$dump/fd 2>/dev/null | grep -q socket; do
    i=$((i + 1))
    if [ "$i" -ge 200 ]; then echo "candump never opened its socket"; exit 1; fi
    sleep 0.05
done
cansend vcan0 {classic}
cansend vcan0 {fd}
(sleep 20; kill $dump 2>/dev/null) &
guard=$!
wait $dump
kill $guard 2>/dev/null || true
cat "$R/candump.log"
{exe} hil-smoke --in-guest "$R/probe.txt"
cat "$R/probe.txt"
"#,
        classic = CLASSIC_FRAME,
        fd = FD_FRAME,
        exe = shell_quote(&exe.to_string_lossy()),
    )
}

/// Checks that a `candump -L` log holds both smoke frames on `vcan0`.
fn check_candump(log: &str) -> Result<(), String> {
    for frame in [CLASSIC_FRAME, FD_FRAME] {
        let seen = log.lines().any(|line| {
            let mut words = line.split_whitespace().skip(1);
            words.next() == Some("vcan0") && words.next().is_some_and(|logged| same_frame(logged, frame))
        });
        if !seen {
            return Err(format!("no `vcan0 {frame}` in the candump log:\n{log}"));
        }
    }
    Ok(())
}

/// Whether two frames in `cansend` syntax are the same. For CAN FD (`id##<flags><data>`) the
/// kernel (6.0 and later) adds the FD-frame flag `CANFD_FDF` (4) to what was sent, so that bit is
/// ignored.
fn same_frame(logged: &str, sent: &str) -> bool {
    const CANFD_FDF: u8 = 0x4;
    match (logged.split_once("##"), sent.split_once("##")) {
        (Some((logged_id, logged_rest)), Some((sent_id, sent_rest))) => {
            let flags = |rest: &str| rest.get(..1).and_then(|f| u8::from_str_radix(f, 16).ok());
            logged_id == sent_id
                && flags(logged_rest).zip(flags(sent_rest)).is_some_and(|(l, s)| l & !CANFD_FDF == s & !CANFD_FDF)
                && logged_rest.get(1..) == sent_rest.get(1..)
        }
        (None, None) => logged == sent,
        _ => false,
    }
}

/// Runs inside the guest: facts about the guest as a host-built Rust binary sees them.
fn probe(out: &Path) -> Result<()> {
    let read =
        |path: &str| fs::read_to_string(path).map(|s| s.trim().to_owned()).unwrap_or_else(|e| format!("error: {e}"));
    let shm = Path::new("/dev/shm/tau-hil-probe");
    let shm_ok = fs::write(shm, b"x").and_then(|()| fs::read(shm)).map(|b| b == b"x").unwrap_or(false);
    let _ = fs::remove_file(shm);
    let text = format!(
        "release={}\nvcan0_mtu={}\nvcan0_type={}\ndev_shm_writable={}\nin_guest={}\n",
        read("/proc/sys/kernel/osrelease"),
        read("/sys/class/net/vcan0/mtu"),
        read("/sys/class/net/vcan0/type"),
        if shm_ok { "yes" } else { "no" },
        std::env::var("TAU_HIL").unwrap_or_default(),
    );
    fs::write(out, text).with_context(|| format!("writing {}", out.display()))
}

fn parse_probe(text: &str) -> BTreeMap<String, String> {
    text.lines().filter_map(|l| l.split_once('=')).map(|(k, v)| (k.to_owned(), v.to_owned())).collect()
}

fn check_probe(probe: &BTreeMap<String, String>, release: &str) -> Result<(), String> {
    let expected = [
        ("release", release),
        ("vcan0_mtu", "72"),
        ("vcan0_type", ARPHRD_CAN),
        ("dev_shm_writable", "yes"),
        ("in_guest", "1"),
    ];
    for (key, want) in expected {
        let got = probe.get(key).map(String::as_str);
        if got != Some(want) {
            return Err(format!("{key} is {got:?}, expected {want:?}"));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn candump_log_with_both_frames_passes() {
        let log = "(1765640000.000001) vcan0 123#0102030405060708\n\
                   (1765640000.000200) vcan0 123##100112233445566778899AABBCCDDEEFF\n";
        assert_eq!(check_candump(log), Ok(()));
        // As Debian's 6.1 kernel logs it: CANFD_FDF added to the flags.
        let fdf = "(1797175470.832850) vcan0 123#0102030405060708\n\
                   (1797175470.926775) vcan0 123##500112233445566778899AABBCCDDEEFF\n";
        assert_eq!(check_candump(fdf), Ok(()));
    }

    #[test]
    fn candump_log_missing_the_fd_frame_fails() {
        let log = "(1765640000.000001) vcan0 123#0102030405060708\n";
        assert!(check_candump(log).unwrap_err().contains(FD_FRAME));
        // The frame on another interface does not count.
        let other = "(1.0) vcan1 123#0102030405060708\n(1.1) vcan1 123##100112233445566778899AABBCCDDEEFF\n";
        assert!(check_candump(other).is_err());
    }

    #[test]
    fn frames_compare_by_id_flags_and_data() {
        assert!(same_frame("123#0102", "123#0102"));
        assert!(!same_frame("123#0102", "124#0102"));
        assert!(same_frame("123##5AA", "123##1AA"));
        assert!(!same_frame("123##4AA", "123##1AA"), "bit-rate switch lost");
        assert!(!same_frame("123##1AB", "123##1AA"));
        assert!(!same_frame("123#AA", "123##1AA"));
    }

    #[test]
    fn probe_is_checked_field_by_field() {
        let good = "release=6.1.0-58-amd64\nvcan0_mtu=72\nvcan0_type=280\ndev_shm_writable=yes\nin_guest=1\n";
        assert_eq!(check_probe(&parse_probe(good), "6.1.0-58-amd64"), Ok(()));
        let classic_only = good.replace("vcan0_mtu=72", "vcan0_mtu=16");
        assert_eq!(
            check_probe(&parse_probe(&classic_only), "6.1.0-58-amd64"),
            Err("vcan0_mtu is Some(\"16\"), expected \"72\"".to_owned())
        );
        assert!(check_probe(&parse_probe(good), "6.12.0-1-amd64").is_err());
    }

    #[test]
    fn smoke_script_runs_the_host_binary_by_its_host_path() {
        let script = smoke_script(Path::new("/work/target-hil/debug/xtask"));
        assert!(script.contains("\n/work/target-hil/debug/xtask hil-smoke --in-guest \"$R/probe.txt\"\n"));
        assert!(script.contains(&format!("cansend vcan0 {CLASSIC_FRAME}\n")));
        assert!(script.contains(&format!("cansend vcan0 {FD_FRAME}\n")));
        assert!(script.find("candump -L").unwrap() < script.find("cansend").unwrap());
    }
}
