//! The HIL guest's public API: [`prepare`] a cached kernel + initramfs image, then [`run`] a shell
//! job in a qemu guest whose kernel has SocketCAN and `vcan0`, chrooted into the host's own root
//! filesystem (read-only) so host-built binaries run unchanged, with one writable results folder.
//!
//! Not here: the qemu command line (`qemu`), `/init` and the initramfs (`initramfs`), apt
//! (`apt`), or any particular test (`smoke`, and the future `cargo xtask hil` runner).
//!
//! Paths are the same on both sides: the guest's chroot is the host's `/`, and the results folder
//! is bind-mounted at its own host path. Inside the chroot `/tmp`, `/var/tmp`, `/run` and `/dev/shm`
//! are fresh tmpfs, so a job's working directory must not live there.
//!
//! A runner passes host-built binaries by their host paths:
//!
//! ```text
//! let image = guest::prepare(&guest::default_cache_dir())?;
//! let script = format!("{} --iface vcan0 & sim=$!\n{} --config config/hil.toml --once\n",
//!     shell_quote(simdev.to_str()?), shell_quote(taud.to_str()?));
//! let mut job = GuestJob::new(script, Duration::from_secs(120), target_dir.join("hil/run-1"));
//! job.workdir = workspace_root;
//! let outcome = guest::run(&image, job)?;   // Err: the guest died or timed out
//! ensure!(outcome.exit_code == 0, "…; see {}/console.log", outcome.results_dir.display());
//! ```

use std::fs;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, bail};

use super::apt::{Apt, KernelPackage};
use super::exec::Exec;
pub use super::exec::shell_quote;
use super::initramfs::{
    self, Contents, HARNESS_DIR, MARK_FATAL, MARK_JOB_EXIT, MARK_JOB_START, OPTIONAL_MODULES, REQUIRED_MODULES,
};
use super::kernel;
pub use super::qemu::Echo;
use super::qemu::{self, Machine};

/// The cache folder when `TAU_HIL_CACHE` is not set.
pub const DEFAULT_CACHE_DIR: &str = "/var/cache/tau-hil";

/// Where `qemu-system-x86` puts the emulator.
const QEMU: &str = "/usr/bin/qemu-system-x86_64";
/// Where `busybox-static` puts busybox.
const BUSYBOX: &str = "/bin/busybox";
/// Remembers which kernel `linux-image-amd64` pointed to, for as long as apt's lists are unchanged.
const RESOLVED_FILE: &str = "resolved-kernel";
/// Marks a complete kernel folder in the cache; holds what it was made from.
const READY_FILE: &str = "READY";
/// Host folders that the guest covers with a fresh tmpfs inside the chroot (besides /dev/shm), unless the job's
/// working folder lies in one of them: then that one stays the host's (read-only) folder, so that a workspace
/// cloned under /tmp (as CI may do) still works.
const GUEST_TMPFS: [&str; 3] = ["/tmp", "/var/tmp", "/run"];

/// The scratch folders covered by tmpfs for a job working in `workdir`.
fn scratch_dirs(workdir: &Path) -> Vec<&'static str> {
    GUEST_TMPFS.iter().copied().filter(|d| !workdir.starts_with(d)).collect()
}

/// The writable temporary folder of a job (HOME and TMPDIR).
fn temp_dir(workdir: &Path) -> &'static str {
    scratch_dirs(workdir).into_iter().find(|d| *d != "/run").unwrap_or("/dev/shm")
}
/// Host folders that make no sense as a job's working or results folder.
const GUEST_SPECIAL: [&str; 3] = ["/proc", "/sys", "/dev"];
/// `PATH` inside the chroot.
const GUEST_PATH: &str = "/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin";
/// The uncompressed kernel, when it could be made (see `kernel`); else the guest boots `vmlinuz`.
const VMLINUX: &str = "vmlinux";
/// Bumped whenever a kernel folder's contents change meaning, so old cache entries are remade.
const CACHE_LAYOUT: u32 = 2;
/// How many console lines an error quotes.
const CONSOLE_TAIL_LINES: usize = 40;
const UNPACK_TIMEOUT: Duration = Duration::from_secs(600);

/// A bootable guest: a Debian stock kernel and an initramfs made for it, both in the cache.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct GuestImage {
    /// Debian package of the kernel, e.g. `linux-image-6.1.0-58-amd64`.
    pub kernel_package: String,
    /// Its version, e.g. `6.1.194-1`.
    pub kernel_version: String,
    /// The guest's `uname -r`, e.g. `6.1.0-58-amd64`.
    pub kernel_release: String,
    /// The kernel qemu boots: the uncompressed `vmlinux` (PVH entry) when it could be made, else `vmlinuz`.
    pub kernel: PathBuf,
    /// The gzip-compressed newc initramfs.
    pub initramfs: PathBuf,
    /// The emulator.
    pub qemu: PathBuf,
}

/// One shell script to run in the guest, and how.
#[derive(Clone, Debug)]
pub struct GuestJob {
    /// POSIX shell (the host's `/bin/sh`) run in the chroot, after `cd` into [`Self::workdir`].
    /// `$TAU_HIL_RESULTS` names the writable results folder. Its exit status is the outcome's.
    pub script: String,
    /// For the whole run, boot included; qemu is killed when it passes.
    pub timeout: Duration,
    /// Host folder, created if missing, shared writable at the same path in the guest.
    pub results_dir: PathBuf,
    /// Host folder the script starts in (read-only in the guest). Default: the current folder.
    pub workdir: PathBuf,
    /// Extra environment for the script, on top of `PATH`, `HOME=/tmp`, `TMPDIR`, `LANG`,
    /// `TAU_HIL=1` and `TAU_HIL_RESULTS`.
    pub env: Vec<(String, String)>,
    /// vcan interfaces to create (MTU 72, CAN FD capable, up). Default: `vcan0`, `vcan1`.
    pub vcan: Vec<String>,
    /// Guest memory. Default: 1024 MiB.
    pub memory_mib: u32,
    /// Guest CPUs. Default: 2, so a daemon and a simulated device each get one.
    pub cpus: u32,
    /// What of the console is echoed to stderr while it runs. Default: [`Echo::from_env`].
    pub echo: Echo,
}

impl GuestJob {
    /// A job with the defaults described on each field.
    pub fn new(script: impl Into<String>, timeout: Duration, results_dir: impl Into<PathBuf>) -> GuestJob {
        GuestJob {
            script: script.into(),
            timeout,
            results_dir: results_dir.into(),
            workdir: std::env::current_dir().unwrap_or_else(|_| PathBuf::from("/")),
            env: Vec::new(),
            vcan: vec!["vcan0".to_owned(), "vcan1".to_owned()],
            memory_mib: 1024,
            cpus: 2,
            echo: Echo::from_env(),
        }
    }
}

/// What a job that ran to its end left behind.
#[derive(Clone, Debug)]
pub struct GuestOutcome {
    /// The script's exit status (`0` is success).
    pub exit_code: i32,
    /// The whole serial console: kernel messages, `/init`'s `tau-hil:` lines and the job's output.
    /// Also saved as `console.log` in the results folder.
    pub console_log: String,
    /// The results folder (canonical path).
    pub results_dir: PathBuf,
    /// From starting qemu to the job's first command.
    pub boot_to_job: Option<Duration>,
    /// From starting qemu to its exit.
    pub total: Duration,
}

/// The cache folder: `TAU_HIL_CACHE`, else [`DEFAULT_CACHE_DIR`].
pub fn default_cache_dir() -> PathBuf {
    std::env::var_os("TAU_HIL_CACHE").map(PathBuf::from).unwrap_or_else(|| PathBuf::from(DEFAULT_CACHE_DIR))
}

/// Makes sure the host has qemu, busybox-static, cpio and can-utils (installing what is missing),
/// and that `cache_dir` holds the current stock kernel and an initramfs for it (downloading and
/// building only what is missing). Needs root and the Debian archive only when something is missing.
pub fn prepare(cache_dir: &Path) -> Result<GuestImage> {
    let apt = Apt::new();
    eprintln!("hil: checking host packages ...");
    apt.ensure_host_packages()?;
    initramfs::check_busybox(Path::new(BUSYBOX))?;

    fs::create_dir_all(cache_dir).with_context(|| {
        format!("cannot create the cache folder {}: set TAU_HIL_CACHE to a writable folder", cache_dir.display())
    })?;
    let memo = cache_dir.join(RESOLVED_FILE);
    let mut kernel = apt.resolve_kernel_memo(&memo, true)?;
    eprintln!("hil: kernel {} {}", kernel.name, kernel.version);
    if let Err(first) = ensure_kernel(&apt, &kernel, cache_dir) {
        // Stale package lists name a version the archive no longer has: update, resolve, retry.
        if apt.updated() {
            return Err(first);
        }
        eprintln!("hil: {first:#}\nhil: updating the package lists and retrying");
        apt.update_once()?;
        kernel = apt.resolve_kernel_memo(&memo, false)?;
        eprintln!("hil: kernel {} {}", kernel.name, kernel.version);
        ensure_kernel(&apt, &kernel, cache_dir)?;
    }
    let kernel_dir = kernel_dir(cache_dir, &kernel);

    let modules_dir = kernel_dir.join("modules");
    let module_file = |name: &str| modules_dir.join(format!("{name}.ko"));
    let required: Vec<String> = REQUIRED_MODULES.iter().map(|m| (*m).to_owned()).collect();
    let optional: Vec<String> =
        OPTIONAL_MODULES.iter().filter(|m| module_file(m).exists()).map(|m| (*m).to_owned()).collect();
    let contents = Contents {
        busybox: PathBuf::from(BUSYBOX),
        modules: required.iter().chain(&optional).map(|m| (m.clone(), module_file(m))).collect(),
        init: initramfs::init_script(&required, &optional),
    };
    let initramfs_path = kernel_dir.join(format!("initramfs-{}.cpio.gz", contents.hash()?));
    if initramfs_path.exists() {
        eprintln!("hil: initramfs cached: {}", initramfs_path.display());
    } else {
        eprintln!("hil: building {} ...", initramfs_path.display());
        let scratch = kernel_dir.join(format!(".initramfs.partial-{}", std::process::id()));
        remove_if_present(&scratch)?;
        fs::create_dir_all(&scratch)?;
        let out = scratch.join("initramfs.cpio.gz");
        initramfs::build(&contents, &scratch.join("tree"), &out)?;
        fs::rename(&out, &initramfs_path)
            .with_context(|| format!("moving the initramfs to {}", initramfs_path.display()))?;
        remove_if_present(&scratch)?;
    }

    let boot_kernel = [VMLINUX, "vmlinuz"]
        .iter()
        .map(|name| kernel_dir.join(name))
        .find(|path| path.is_file())
        .with_context(|| format!("{} has no kernel; remove it to have it made again", kernel_dir.display()))?;
    Ok(GuestImage {
        kernel_package: kernel.name.clone(),
        kernel_version: kernel.version.clone(),
        kernel_release: kernel.release().to_owned(),
        kernel: boot_kernel,
        initramfs: initramfs_path,
        qemu: PathBuf::from(QEMU),
    })
}

fn kernel_dir(cache_dir: &Path, kernel: &KernelPackage) -> PathBuf {
    cache_dir.join(format!("kernel-{}", kernel.cache_key()))
}

/// Makes sure the cache holds `kernel`, unpacked; downloads it if not.
fn ensure_kernel(apt: &Apt, kernel: &KernelPackage, cache_dir: &Path) -> Result<()> {
    let kernel_dir = kernel_dir(cache_dir, kernel);
    let stamp = ready_stamp(kernel);
    if fs::read_to_string(kernel_dir.join(READY_FILE)).ok().as_deref() == Some(stamp.as_str()) {
        eprintln!("hil: kernel cached in {}", kernel_dir.display());
        return Ok(());
    }
    unpack_kernel(apt, kernel, cache_dir, &kernel_dir, &stamp)
}

/// What a complete kernel folder was made from: the package, and the module lists it was searched
/// for, so that a change of the lists unpacks again.
fn ready_stamp(kernel: &KernelPackage) -> String {
    format!(
        "{} {}\nlayout: {CACHE_LAYOUT}\nrequired: {}\noptional: {}\n",
        kernel.name,
        kernel.version,
        REQUIRED_MODULES.join(" "),
        OPTIONAL_MODULES.join(" ")
    )
}

/// Downloads and unpacks `kernel`, and keeps only `vmlinuz` and the decompressed modules in
/// `kernel_dir`. Works in a scratch folder renamed into place at the end, so an interrupted run
/// leaves no half-made cache entry.
fn unpack_kernel(apt: &Apt, kernel: &KernelPackage, cache_dir: &Path, kernel_dir: &Path, stamp: &str) -> Result<()> {
    let scratch = cache_dir.join(format!(".kernel-{}.partial-{}", kernel.cache_key(), std::process::id()));
    remove_if_present(&scratch)?;
    fs::create_dir_all(&scratch).with_context(|| format!("creating {}", scratch.display()))?;
    let result = unpack_kernel_into(apt, kernel, &scratch, kernel_dir, stamp);
    if result.is_err() {
        // Half a kernel package is no use to the next run; failing to remove it only costs disk.
        let _ = fs::remove_dir_all(&scratch);
    }
    result
}

fn unpack_kernel_into(apt: &Apt, kernel: &KernelPackage, scratch: &Path, kernel_dir: &Path, stamp: &str) -> Result<()> {
    let scratch = scratch.to_path_buf();

    eprintln!("hil: downloading {} {} (apt-get download) ...", kernel.name, kernel.version);
    let deb = apt.download(kernel, &scratch)?;
    eprintln!("hil: unpacking {} ...", deb.display());
    let unpacked = scratch.join("unpacked");
    Exec::new("dpkg", UNPACK_TIMEOUT)
        .arg("-x")
        .arg(&deb)
        .arg(&unpacked)
        .run()
        .context("unpacking the kernel package")?;

    let release = kernel.release();
    let vmlinuz = unpacked.join("boot").join(format!("vmlinuz-{release}"));
    if !vmlinuz.is_file() {
        bail!("{} has no boot/vmlinuz-{release}; is {} a kernel image package?", deb.display(), kernel.name);
    }
    fs::copy(&vmlinuz, scratch.join("vmlinuz")).context("copying vmlinuz")?;
    match kernel::extract_vmlinux(&scratch.join("vmlinuz"), &scratch, &scratch.join(VMLINUX)) {
        Ok(()) => eprintln!("hil: decompressed vmlinux for direct (PVH) boot"),
        Err(e) => eprintln!("hil: no direct boot, the guest boots the bzImage (slower): {e:#}"),
    }

    let release_dir = ["lib/modules", "usr/lib/modules"]
        .iter()
        .map(|base| unpacked.join(base).join(release))
        .find(|dir| dir.is_dir())
        .with_context(|| format!("{} has no lib/modules/{release}", deb.display()))?;
    let found = initramfs::find_modules(&release_dir, &REQUIRED_MODULES, &OPTIONAL_MODULES)?;
    let modules_dir = scratch.join("modules");
    fs::create_dir_all(&modules_dir)?;
    let mut order = Vec::new();
    for (name, source, compression) in &found {
        let dest = modules_dir.join(format!("{name}.ko"));
        initramfs::decompress_module(source, *compression, &dest)?;
        order.push((name.clone(), initramfs::module_depends(&dest)?));
    }
    initramfs::check_load_order(&order).map_err(|problem| {
        anyhow::anyhow!("the module load order in xtask/src/hil/initramfs.rs does not fit {}: {problem}", kernel.name)
    })?;

    fs::remove_dir_all(&unpacked)?;
    fs::remove_file(&deb)?;
    fs::write(scratch.join(READY_FILE), stamp)?;
    // Another prepare may have finished the same kernel meanwhile, and may be booting from it:
    // keep that one rather than replacing it under its feet.
    if fs::read_to_string(kernel_dir.join(READY_FILE)).ok().as_deref() == Some(stamp) {
        remove_if_present(&scratch)?;
        eprintln!("hil: kernel cached in {} (by another run)", kernel_dir.display());
        return Ok(());
    }
    remove_if_present(kernel_dir)?;
    fs::rename(&scratch, kernel_dir).with_context(|| format!("moving the kernel into {}", kernel_dir.display()))?;
    eprintln!("hil: kernel cached in {}", kernel_dir.display());
    Ok(())
}

fn remove_if_present(path: &Path) -> Result<()> {
    match fs::remove_dir_all(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(e).with_context(|| format!("removing {}", path.display()))
        }
        _ => Ok(()),
    }
}

/// Boots `image`, runs `job` and returns how it ended. A script that exits non-zero is an `Ok`
/// outcome with that code; a guest that never reports an exit code (boot failure, panic, timeout)
/// is an error quoting the end of the console.
pub fn run(image: &GuestImage, job: GuestJob) -> Result<GuestOutcome> {
    for name in &job.vcan {
        check_interface_name(name)?;
    }
    for (key, _) in &job.env {
        check_env_key(key)?;
    }
    fs::create_dir_all(&job.results_dir)
        .with_context(|| format!("creating the results folder {}", job.results_dir.display()))?;
    let results_dir = job.results_dir.canonicalize()?;
    let workdir = job
        .workdir
        .canonicalize()
        .with_context(|| format!("the job's working folder {} does not exist", job.workdir.display()))?;
    check_guest_paths(&results_dir, &workdir)?;

    let harness = results_dir.join(HARNESS_DIR);
    remove_if_present(&harness)?;
    fs::create_dir_all(&harness)?;
    let job_path = harness.join("job.sh");
    fs::write(&job_path, job_script(&results_dir, &workdir, &job.env, &job.script))?;
    fs::write(harness.join("guest.conf"), guest_conf(&results_dir, &job_path, &job.vcan, &workdir))?;
    let console_path = results_dir.join("console.log");
    if console_path.exists() {
        fs::remove_file(&console_path)?;
    }

    let machine = Machine {
        qemu: image.qemu.clone(),
        kernel: image.kernel.clone(),
        initramfs: image.initramfs.clone(),
        memory_mib: job.memory_mib,
        cpus: job.cpus,
        host_root: PathBuf::from("/"),
        results_dir: results_dir.clone(),
    };
    eprintln!("hil: booting {} (TCG, {} CPUs, {} MiB) ...", image.kernel_release, job.cpus, job.memory_mib);
    let console = qemu::run(&machine, job.timeout, job.echo)?;
    let console_log = console.text();
    fs::write(&console_path, &console_log).with_context(|| format!("writing {}", console_path.display()))?;

    let tail = || {
        let mut s =
            format!("; the console ({}) ends with:\n{}", console_path.display(), console.tail(CONSOLE_TAIL_LINES));
        if !console.qemu_stderr.trim().is_empty() {
            s.push_str(&format!("qemu's stderr:\n{}", console.qemu_stderr));
        }
        s
    };
    if console.status.is_none() {
        bail!("the guest did not finish within {} s and was killed{}", job.timeout.as_secs(), tail());
    }
    let exit_path = harness.join("exit_code");
    let exit_text = match fs::read_to_string(&exit_path) {
        Ok(text) => text,
        Err(_) => {
            let reason = death_reason(&console_log);
            bail!("the guest ended without writing {} ({reason}){}", exit_path.display(), tail());
        }
    };
    let exit_code = exit_text
        .trim()
        .parse::<i32>()
        .with_context(|| format!("{} holds {exit_text:?}, not an exit code", exit_path.display()))?;
    Ok(GuestOutcome { exit_code, console_log, results_dir, boot_to_job: console.boot_to_job, total: console.total })
}

/// Why a guest that wrote no exit code died, as far as its console tells.
fn death_reason(console: &str) -> String {
    if let Some(line) = console.lines().find(|l| l.contains(MARK_FATAL)) {
        return format!("/init gave up: {}", line.split(MARK_FATAL).nth(1).unwrap_or(line).trim());
    }
    if let Some(line) = console.lines().find(|l| l.contains("Kernel panic")) {
        return format!("kernel panic: {}", line.trim());
    }
    if console.contains(MARK_JOB_START) && !console.contains(MARK_JOB_EXIT) {
        return "the guest stopped while the job was running: the job powered it off, or the kernel died quietly"
            .to_owned();
    }
    if console.trim().is_empty() {
        return "no console output at all: did qemu start the kernel?".to_owned();
    }
    "no /init error or kernel panic on the console".to_owned()
}

/// Checks that the results and working folders are visible at their host paths in the guest.
fn check_guest_paths(results_dir: &Path, workdir: &Path) -> Result<()> {
    if results_dir == Path::new("/") {
        bail!("the results folder must not be /");
    }
    if let Some(special) = GUEST_SPECIAL.iter().find(|p| results_dir.starts_with(p)) {
        bail!("the results folder {} lies under {special}, which the guest replaces", results_dir.display());
    }
    if let Some(hidden) = GUEST_SPECIAL.iter().find(|p| workdir.starts_with(p)) {
        bail!(
            "the job's working folder {} lies under {hidden}, a kernel filesystem in the guest; use a folder \
             elsewhere (e.g. in the workspace)",
            workdir.display()
        );
    }
    Ok(())
}

fn check_interface_name(name: &str) -> Result<()> {
    let ok =
        !name.is_empty() && name.len() <= 15 && name.bytes().all(|b| b.is_ascii_alphanumeric() || b"_-.".contains(&b));
    if !ok {
        bail!("{name:?} is not a valid interface name (1 to 15 of A-Z a-z 0-9 _ - .)");
    }
    Ok(())
}

fn check_env_key(key: &str) -> Result<()> {
    let mut bytes = key.bytes();
    let ok = bytes.next().is_some_and(|b| b.is_ascii_alphabetic() || b == b'_')
        && bytes.all(|b| b.is_ascii_alphanumeric() || b == b'_');
    if !ok {
        bail!("{key:?} is not a valid environment variable name");
    }
    Ok(())
}

/// `.hil/guest.conf`, sourced by `/init` (busybox sh) from the results share.
fn guest_conf(results_dir: &Path, job_path: &Path, vcan: &[String], workdir: &Path) -> String {
    format!(
        "# Read by the guest's /init (xtask/src/hil/initramfs.rs).\nTAU_HIL_RESULTS={}\nTAU_HIL_JOB={}\nTAU_HIL_VCAN={}\nTAU_HIL_TMPFS={}\n",
        shell_quote(&results_dir.to_string_lossy()),
        shell_quote(&job_path.to_string_lossy()),
        shell_quote(&vcan.join(" ")),
        shell_quote(&scratch_dirs(workdir).join(" ")),
    )
}

/// `.hil/job.sh`: the environment, `cd` into the working folder, then the job's own script.
fn job_script(results_dir: &Path, workdir: &Path, env: &[(String, String)], script: &str) -> String {
    let mut s =
        String::from("#!/bin/sh\n# Job wrapper written by xtask/src/hil/guest.rs; runs in the guest's chroot.\n");
    let base = [
        ("PATH", GUEST_PATH.to_owned()),
        ("HOME", temp_dir(workdir).to_owned()),
        ("TMPDIR", temp_dir(workdir).to_owned()),
        ("LANG", "C.UTF-8".to_owned()),
        ("TAU_HIL", "1".to_owned()),
        ("TAU_HIL_RESULTS", results_dir.to_string_lossy().into_owned()),
    ];
    for (key, value) in
        base.iter().map(|(k, v)| (*k, v.as_str())).chain(env.iter().map(|(k, v)| (k.as_str(), v.as_str())))
    {
        s.push_str(&format!("export {key}={}\n", shell_quote(value)));
    }
    s.push_str(&format!("cd {} || exit 125\n", shell_quote(&workdir.to_string_lossy())));
    s.push_str(script);
    if !script.ends_with('\n') {
        s.push('\n');
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn job_script_sets_the_environment_then_changes_folder_then_runs_the_script() {
        let env = vec![("RUST_LOG".to_owned(), "debug".to_owned()), ("ODD".to_owned(), "it's".to_owned())];
        let s = job_script(Path::new("/work/out"), Path::new("/work/main"), &env, "candump -L vcan0");
        let expected = "\
#!/bin/sh
# Job wrapper written by xtask/src/hil/guest.rs; runs in the guest's chroot.
export PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin
export HOME=/tmp
export TMPDIR=/tmp
export LANG=C.UTF-8
export TAU_HIL=1
export TAU_HIL_RESULTS=/work/out
export RUST_LOG=debug
export ODD='it'\\''s'
cd /work/main || exit 125
candump -L vcan0
";
        assert_eq!(s, expected);
    }

    #[test]
    fn guest_conf_quotes_paths() {
        let conf = guest_conf(
            Path::new("/work/my results"),
            Path::new("/work/my results/.hil/job.sh"),
            &["vcan0".to_owned(), "vcan1".to_owned()],
            Path::new("/work/main"),
        );
        assert!(conf.contains("\nTAU_HIL_TMPFS='/tmp /var/tmp /run'\n"), "{conf}");
        let in_tmp = guest_conf(Path::new("/work/r"), Path::new("/work/r/.hil/job.sh"), &[], Path::new("/tmp/clone"));
        assert!(in_tmp.contains("\nTAU_HIL_TMPFS='/var/tmp /run'\n"), "{in_tmp}");
        assert_eq!(temp_dir(Path::new("/tmp/clone")), "/var/tmp");
        assert_eq!(temp_dir(Path::new("/work/main")), "/tmp");
        assert!(conf.contains("\nTAU_HIL_RESULTS='/work/my results'\n"), "{conf}");
        assert!(conf.contains("\nTAU_HIL_JOB='/work/my results/.hil/job.sh'\n"), "{conf}");
        assert!(conf.contains("\nTAU_HIL_VCAN='vcan0 vcan1'\n"), "{conf}");
    }

    fn check_paths(results: &str, workdir: &str, expected_error: Option<&str>) {
        let got = check_guest_paths(Path::new(results), Path::new(workdir)).err().map(|e| e.to_string());
        match (got, expected_error) {
            (None, None) => {}
            (Some(message), Some(needle)) => assert!(message.contains(needle), "{message}"),
            (got, expected) => panic!("{results} {workdir}: got {got:?}, expected {expected:?}"),
        }
    }

    #[test]
    fn guest_paths() {
        check_paths("/work/target-hil/hil-smoke", "/work/main", None);
        check_paths("/tmp/results", "/work/main", None);
        check_paths("/", "/work/main", Some("must not be /"));
        check_paths("/dev/shm/x", "/work/main", Some("under /dev"));
        check_paths("/work/r", "/tmp/build", None);
        check_paths("/work/r", "/proc/1", Some("under /proc"));
        check_paths("/work/r", "/tmpfoo", None);
    }

    #[test]
    fn names_are_validated() {
        assert!(check_interface_name("vcan0").is_ok());
        assert!(check_interface_name("can-bus.1").is_ok());
        assert!(check_interface_name("").is_err());
        assert!(check_interface_name("a_name_far_too_long").is_err());
        assert!(check_interface_name("vcan0; reboot").is_err());
        assert!(check_env_key("RUST_LOG").is_ok());
        assert!(check_env_key("_x1").is_ok());
        assert!(check_env_key("1X").is_err());
        assert!(check_env_key("A-B").is_err());
    }

    #[test]
    fn death_reasons() {
        assert_eq!(death_reason("boot\ntau-hil: FATAL: insmod vcan failed\n"), "/init gave up: insmod vcan failed");
        assert!(death_reason("[ 1.0] Kernel panic - not syncing: VFS").starts_with("kernel panic"));
        assert!(death_reason("").contains("no console output"));
        assert!(death_reason("tau-hil: job start\ngoing down\n").contains("while the job was running"));
    }

    #[test]
    fn ready_stamp_names_the_package_and_module_lists() {
        let kernel = KernelPackage { name: "linux-image-6.1.0-58-amd64".into(), version: "6.1.194-1".into() };
        let stamp = ready_stamp(&kernel);
        assert!(stamp.starts_with("linux-image-6.1.0-58-amd64 6.1.194-1\n"));
        assert!(stamp.contains("virtio_ring virtio "));
    }

    /// Tests that boot the real guest. They need root, and the Debian archive on the first run;
    /// run them with `cargo test -p xtask -- --ignored`.
    mod booting {
        use super::super::*;

        fn image() -> GuestImage {
            prepare(&default_cache_dir()).expect("prepare")
        }

        fn results(name: &str) -> PathBuf {
            let exe = std::env::current_exe().unwrap();
            let dir = exe.parent().unwrap().parent().unwrap().join("hil-tests").join(name);
            let _ = fs::remove_dir_all(&dir);
            dir
        }

        fn job(script: &str, timeout_s: u64, name: &str) -> GuestJob {
            let mut job = GuestJob::new(script, Duration::from_secs(timeout_s), results(name));
            job.workdir = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
            job
        }

        #[test]
        #[ignore = "boots a qemu guest: needs root and, once, the Debian archive"]
        fn the_scripts_exit_code_and_files_come_back() {
            let mut job = job(
                "echo \"$GREETING\" >\"$TAU_HIL_RESULTS/out.txt\"; pwd >>\"$TAU_HIL_RESULTS/out.txt\"; exit 7",
                120,
                "exit",
            );
            job.env.push(("GREETING".to_owned(), "hello guest".to_owned()));
            let outcome = run(&image(), job).unwrap();
            assert_eq!(outcome.exit_code, 7);
            let out = fs::read_to_string(outcome.results_dir.join("out.txt")).unwrap();
            // The job starts in the canonical path of its working folder.
            let workdir = Path::new(env!("CARGO_MANIFEST_DIR")).canonicalize().unwrap();
            assert_eq!(out, format!("hello guest\n{}\n", workdir.display()));
            assert!(outcome.results_dir.join("console.log").is_file());
        }

        #[test]
        #[ignore = "boots a qemu guest: needs root and, once, the Debian archive"]
        fn a_job_past_its_timeout_is_killed() {
            let started = std::time::Instant::now();
            let err = run(&image(), job("echo sleeping; sleep 600", 20, "timeout")).unwrap_err();
            assert!(started.elapsed() < Duration::from_secs(40));
            let message = format!("{err:#}");
            eprintln!("{message}");
            assert!(message.contains("did not finish within 20 s"), "{message}");
            assert!(message.contains("sleeping"), "the console tail is quoted: {message}");
        }

        #[test]
        #[ignore = "boots a qemu guest: needs root and, once, the Debian archive"]
        fn a_guest_that_dies_without_an_exit_code_is_an_error() {
            // Power off at once, before /init can write the exit code.
            let err =
                run(&image(), job("echo going down; echo o >/proc/sysrq-trigger; sleep 30", 120, "dies")).unwrap_err();
            let message = format!("{err:#}");
            eprintln!("{message}");
            assert!(message.contains("ended without writing"), "{message}");
            assert!(message.contains("going down"), "{message}");
            assert!(message.contains("while the job was running"), "{message}");
        }

        #[test]
        #[ignore = "boots a qemu guest: needs root and, once, the Debian archive"]
        fn the_results_folder_may_live_under_tmp() {
            let dir = std::env::temp_dir().join(format!("tau-hil-test-{}", std::process::id()));
            let mut job = job("touch \"$TAU_HIL_RESULTS/made-in-guest\"", 120, "unused");
            job.results_dir = dir.clone();
            let outcome = run(&image(), job).unwrap();
            assert_eq!(outcome.exit_code, 0);
            assert!(dir.join("made-in-guest").is_file());
            fs::remove_dir_all(&dir).unwrap();
        }
    }
}
