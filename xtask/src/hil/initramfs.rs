//! The guest's initramfs: which kernel modules it carries and in what order they load, the `/init`
//! script that mounts the shares, brings up vcan and runs the job, and packing it all with
//! `cpio -H newc` and gzip.
//!
//! Not here: getting the kernel package (`apt`), the cache layout (`guest`), or anything about a
//! particular job: `/init` reads the job from the results share at boot, so one image serves all jobs.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, bail};

use super::exec::Exec;

/// Modules the guest cannot work without, in load order. Nothing in the initramfs knows module
/// dependencies (no `modprobe`, no `modules.dep`), so this order is the dependency order; it is
/// checked against each module's own `depends=` entry when the kernel is unpacked.
pub(super) const REQUIRED_MODULES: [&str; 14] = [
    "can",
    "can-raw",
    "can-dev",
    "vcan",
    "virtio_ring",
    "virtio",
    "virtio_pci_modern_dev",
    "virtio_pci_legacy_dev",
    "virtio_pci",
    "9pnet",
    "9pnet_virtio",
    "netfs",
    "fscache",
    "9p",
];

/// Modules loaded after the required ones when the kernel ships them; a failure only warns.
pub(super) const OPTIONAL_MODULES: [&str; 4] = ["can-bcm", "can-gw", "can-isotp", "vxcan"];

/// The busybox applets `/init` calls, linked into `/bin` of the initramfs.
pub(super) const APPLETS: [&str; 14] = [
    "sh", "cat", "chroot", "echo", "env", "insmod", "ip", "mkdir", "mount", "mv", "poweroff", "sleep", "sync", "uname",
];

/// The 9p mount tags shared by `qemu` and `/init`.
pub(super) const HOST_TAG: &str = "host";
pub(super) const RESULTS_TAG: &str = "results";

/// Folder of the results share, relative to the results directory, that the harness owns.
pub(super) const HARNESS_DIR: &str = ".hil";

/// Console lines `/init` prints; the host times the boot with them.
pub(super) const MARK_JOB_START: &str = "tau-hil: job start";
pub(super) const MARK_JOB_EXIT: &str = "tau-hil: job exit ";
pub(super) const MARK_FATAL: &str = "tau-hil: FATAL: ";

const TOOL_TIMEOUT: Duration = Duration::from_secs(300);

/// How a module file in the kernel package is compressed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Compression {
    None,
    Xz,
    Zstd,
    Gzip,
}

/// The module name and compression of a file name like `can-raw.ko` or `9p.ko.xz`.
pub(super) fn module_file_name(file_name: &str) -> Option<(&str, Compression)> {
    [
        (".ko", Compression::None),
        (".ko.xz", Compression::Xz),
        (".ko.zst", Compression::Zstd),
        (".ko.gz", Compression::Gzip),
    ]
    .into_iter()
    .find_map(|(suffix, compression)| file_name.strip_suffix(suffix).map(|name| (name, compression)))
}

/// The kernel's own spelling of a module name: `can-raw` and `can_raw` are the same module.
pub(super) fn canonical(name: &str) -> String {
    name.replace('-', "_")
}

/// Finds the wanted modules by file name anywhere under `release_dir` (`lib/modules/<release>`).
/// Returns, in `wanted` order, the file of each module found; a missing required module is an
/// error that lists all of them.
pub(super) fn find_modules(
    release_dir: &Path,
    required: &[&str],
    optional: &[&str],
) -> Result<Vec<(String, PathBuf, Compression)>> {
    let mut by_name: BTreeMap<String, (PathBuf, Compression)> = BTreeMap::new();
    let mut pending = vec![release_dir.to_path_buf()];
    while let Some(dir) = pending.pop() {
        for entry in fs::read_dir(&dir).with_context(|| format!("reading {}", dir.display()))? {
            let entry = entry?;
            let path = entry.path();
            if entry.file_type()?.is_dir() {
                pending.push(path);
            } else if let Some((name, compression)) = module_file_name(&entry.file_name().to_string_lossy()) {
                by_name.insert(canonical(name), (path, compression));
            }
        }
    }
    let missing: Vec<&str> = required.iter().copied().filter(|name| !by_name.contains_key(&canonical(name))).collect();
    if !missing.is_empty() {
        bail!(
            "the kernel package lacks module(s) {} under {} (searched by file name, .ko/.ko.xz/.ko.zst/.ko.gz); \
             this kernel cannot run the HIL guest: it needs CONFIG_CAN, CONFIG_CAN_RAW, CONFIG_CAN_VCAN, \
             CONFIG_VIRTIO_PCI, CONFIG_NET_9P_VIRTIO and CONFIG_9P_FS as modules",
            missing.join(", "),
            release_dir.display()
        );
    }
    Ok(required
        .iter()
        .chain(optional)
        .filter_map(|name| {
            let (path, compression) = by_name.get(&canonical(name))?;
            Some(((*name).to_owned(), path.clone(), *compression))
        })
        .collect())
}

/// Writes `source`, decompressed, to `dest`.
pub(super) fn decompress_module(source: &Path, compression: Compression, dest: &Path) -> Result<()> {
    let tool = match compression {
        Compression::None => {
            fs::copy(source, dest).with_context(|| format!("copying {} to {}", source.display(), dest.display()))?;
            return Ok(());
        }
        Compression::Xz => "xz",
        Compression::Zstd => "zstd",
        Compression::Gzip => "gzip",
    };
    let out = fs::File::create(dest).with_context(|| format!("creating {}", dest.display()))?;
    Exec::new(tool, TOOL_TIMEOUT).arg("-dc").arg(source).stdout_file(out).run().with_context(|| {
        format!("decompressing {} needs `{tool}` (Debian package xz-utils, zstd or gzip)", source.display())
    })?;
    Ok(())
}

/// The value of `key` in a module's `.modinfo` strings (`depends=a,b`), read from the raw `.ko`.
pub(super) fn modinfo_field(ko: &[u8], key: &str) -> Option<String> {
    let needle = format!("{key}=");
    ko.split(|&b| b == 0)
        .find_map(|entry| entry.strip_prefix(needle.as_bytes()))
        .map(|value| String::from_utf8_lossy(value).into_owned())
}

/// Checks that each module's dependencies are loaded before it. `modules` is in load order, each
/// with its `depends=` list.
pub(super) fn check_load_order(modules: &[(String, Vec<String>)]) -> Result<(), String> {
    let mut loaded = BTreeSet::new();
    let all: BTreeSet<String> = modules.iter().map(|(name, _)| canonical(name)).collect();
    let mut problems = Vec::new();
    for (name, depends) in modules {
        for dep in depends.iter().map(|d| canonical(d)) {
            if !loaded.contains(&dep) {
                let why = if all.contains(&dep) { "which is loaded after it" } else { "which is not in the initramfs" };
                problems.push(format!("{name} needs {dep}, {why}"));
            }
        }
        loaded.insert(canonical(name));
    }
    if problems.is_empty() { Ok(()) } else { Err(problems.join("; ")) }
}

/// The `depends=` list of a module file, empty when it has none.
pub(super) fn module_depends(ko_path: &Path) -> Result<Vec<String>> {
    let bytes = fs::read(ko_path).with_context(|| format!("reading {}", ko_path.display()))?;
    let depends = modinfo_field(&bytes, "depends").unwrap_or_default();
    Ok(depends.split(',').filter(|d| !d.is_empty()).map(str::to_owned).collect())
}

/// The `/init` script. `required` and `optional` are module names in load order; the modules sit in
/// `/modules/<name>.ko`. At boot it reads `.hil/guest.conf` from the results share, which sets
/// `TAU_HIL_RESULTS` (the results folder's host path), `TAU_HIL_JOB` (the job script's host path)
/// and `TAU_HIL_VCAN` (interface names).
pub(super) fn init_script(required: &[String], optional: &[String]) -> String {
    let mut s = String::new();
    let list = |names: &[String]| names.join(" ");
    let _ = write!(
        s,
        r#"#!/bin/sh
# /init of the tau HIL guest. Generated by xtask/src/hil/initramfs.rs; do not edit.
export PATH=/bin
mount -t devtmpfs devtmpfs /dev
exec </dev/null >/dev/console 2>&1
mount -t proc proc /proc
mount -t sysfs sysfs /sys
say() {{ echo "tau-hil: $*"; }}
die() {{ echo "{fatal}$*"; sync; poweroff -f; sleep 10; }}
say "init started, kernel $(uname -r)"
for m in {required}; do
    insmod "/modules/$m.ko" || die "insmod $m failed"
done
for m in {optional}; do
    insmod "/modules/$m.ko" || say "optional module $m not loaded"
done
mount9p() {{
    n=0
    while ! mount -t 9p -o "trans=virtio,version=9p2000.L,msize=262144$3" "$1" "$2" 2>/mount.err; do
        n=$((n + 1))
        if [ "$n" -ge 50 ]; then cat /mount.err; return 1; fi
        sleep 0.1
    done
}}
mkdir -p /results /mnt
mount9p {results_tag} /results "" || die "cannot mount the 9p share '{results_tag}'"
mount9p {host_tag} /mnt ",ro,cache=loose" || die "cannot mount the 9p share '{host_tag}'"
[ -r /results/{harness}/guest.conf ] || die "the results share has no {harness}/guest.conf"
. /results/{harness}/guest.conf
mount -o bind /proc /mnt/proc || die "cannot bind /proc into the chroot"
mount -o bind /sys /mnt/sys || die "cannot bind /sys into the chroot"
mount -o bind /dev /mnt/dev || die "cannot bind /dev into the chroot"
mkdir -p /mnt/dev/pts /mnt/dev/shm
mount -t devpts devpts /mnt/dev/pts || die "cannot mount /dev/pts"
mount -t tmpfs -o mode=1777 tmpfs /mnt/dev/shm || die "cannot mount /dev/shm"
for d in $TAU_HIL_TMPFS; do
    if [ -d "/mnt$d" ]; then mount -t tmpfs -o mode=1777 tmpfs "/mnt$d" || die "cannot mount $d"; fi
done
mkdir -p "/mnt$TAU_HIL_RESULTS" 2>/dev/null
mount -o bind /results "/mnt$TAU_HIL_RESULTS" || die "cannot bind the results share at $TAU_HIL_RESULTS"
ip link set lo up || die "cannot bring up lo"
for i in $TAU_HIL_VCAN; do
    ip link add dev "$i" type vcan && ip link set "$i" mtu 72 up || die "cannot bring up $i"
done
echo "{start}"
env -i /bin/chroot /mnt /bin/sh "$TAU_HIL_JOB"
rc=$?
echo "{exit}$rc"
echo "$rc" >/results/{harness}/exit_code.partial && mv /results/{harness}/exit_code.partial /results/{harness}/exit_code \
    || say "cannot write the exit code to the results share"
sync
poweroff -f
sleep 10
"#,
        fatal = MARK_FATAL,
        required = list(required),
        optional = list(optional),
        results_tag = RESULTS_TAG,
        host_tag = HOST_TAG,
        harness = HARNESS_DIR,
        start = MARK_JOB_START,
        exit = MARK_JOB_EXIT,
    );
    s
}

/// 64-bit FNV-1a, for cache keys of generated files (stable across Rust versions, unlike `Hash`).
pub(super) struct Fnv64(u64);

impl Fnv64 {
    pub(super) fn new() -> Fnv64 {
        Fnv64(0xcbf2_9ce4_8422_2325)
    }

    pub(super) fn update(&mut self, bytes: &[u8]) -> &mut Fnv64 {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
        // A separator so that ("ab", "c") and ("a", "bc") differ.
        self.0 = (self.0 ^ 0xff).wrapping_mul(0x0000_0100_0000_01b3);
        self
    }

    pub(super) fn hex(&self) -> String {
        format!("{:016x}", self.0)
    }
}

/// Everything the initramfs is made of. Its hash names the cached file, so a change of any input
/// (the script, a module, busybox) builds a new one.
pub(super) struct Contents {
    pub(super) busybox: PathBuf,
    /// `(name, file)` of every module, decompressed, in load order.
    pub(super) modules: Vec<(String, PathBuf)>,
    pub(super) init: String,
}

impl Contents {
    pub(super) fn hash(&self) -> Result<String> {
        let mut h = Fnv64::new();
        h.update(self.init.as_bytes());
        h.update(&fs::read(&self.busybox).with_context(|| format!("reading {}", self.busybox.display()))?);
        for applet in APPLETS {
            h.update(applet.as_bytes());
        }
        for (name, file) in &self.modules {
            h.update(name.as_bytes());
            h.update(&fs::read(file).with_context(|| format!("reading {}", file.display()))?);
        }
        Ok(h.hex())
    }
}

/// Checks that `busybox` is a usable static busybox with every applet `/init` calls.
pub(super) fn check_busybox(busybox: &Path) -> Result<()> {
    let listed = Exec::new(&busybox.to_string_lossy(), Duration::from_secs(30)).arg("--list").run()?.stdout_text();
    let have: BTreeSet<&str> = listed.lines().map(str::trim).collect();
    let missing: Vec<&str> = APPLETS.iter().copied().filter(|a| !have.contains(a)).collect();
    if !missing.is_empty() {
        bail!("{} lacks applet(s) {}: install Debian's busybox-static", busybox.display(), missing.join(", "));
    }
    let ldd = Exec::new("ldd", Duration::from_secs(30)).arg(busybox).run_unchecked();
    if let Ok(ldd) = ldd
        && ldd.status.success()
        && !ldd.stdout_text().contains("not a dynamic executable")
        && !ldd.stdout_text().contains("statically linked")
    {
        bail!("{} is dynamically linked; the initramfs needs Debian's busybox-static", busybox.display());
    }
    Ok(())
}

/// Packs `contents` into a gzip-compressed newc cpio archive at `out`, using `staging` (which must
/// not exist yet) as the scratch tree.
pub(super) fn build(contents: &Contents, staging: &Path, out: &Path) -> Result<()> {
    use std::os::unix::fs::{PermissionsExt, symlink};

    for dir in ["bin", "dev", "proc", "sys", "mnt", "results", "modules"] {
        fs::create_dir_all(staging.join(dir)).with_context(|| format!("creating {}", staging.join(dir).display()))?;
    }
    let busybox = staging.join("bin/busybox");
    fs::copy(&contents.busybox, &busybox).with_context(|| format!("copying {}", contents.busybox.display()))?;
    fs::set_permissions(&busybox, fs::Permissions::from_mode(0o755))?;
    for applet in APPLETS {
        symlink("busybox", staging.join("bin").join(applet)).with_context(|| format!("linking applet {applet}"))?;
    }
    for (name, file) in &contents.modules {
        fs::copy(file, staging.join("modules").join(format!("{name}.ko")))
            .with_context(|| format!("copying module {}", file.display()))?;
    }
    let init = staging.join("init");
    fs::write(&init, &contents.init)?;
    fs::set_permissions(&init, fs::Permissions::from_mode(0o755))?;

    let mut names = Vec::new();
    list_tree(staging, Path::new(""), &mut names)?;
    let listing: String = names.iter().map(|n| format!("{n}\n")).collect();

    let cpio_path = out.with_extension("");
    let cpio_file = fs::File::create(&cpio_path).with_context(|| format!("creating {}", cpio_path.display()))?;
    Exec::new("cpio", TOOL_TIMEOUT)
        .args(["--create", "--format=newc", "--quiet", "--owner=0:0"])
        .current_dir(staging)
        .stdin_bytes(listing.into_bytes())
        .stdout_file(cpio_file)
        .run()
        .context("packing the initramfs with cpio (Debian package cpio)")?;
    let gz_file = fs::File::create(out).with_context(|| format!("creating {}", out.display()))?;
    Exec::new("gzip", TOOL_TIMEOUT)
        .args(["-9", "-n", "-c"])
        .arg(&cpio_path)
        .stdout_file(gz_file)
        .run()
        .context("compressing the initramfs with gzip")?;
    fs::remove_file(&cpio_path)?;
    Ok(())
}

/// Relative paths of everything under `root/rel`, parents before children, sorted.
fn list_tree(root: &Path, rel: &Path, out: &mut Vec<String>) -> Result<()> {
    let mut entries: Vec<_> = fs::read_dir(root.join(rel))?.collect::<std::io::Result<_>>()?;
    entries.sort_by_key(|e| e.file_name());
    for entry in entries {
        let path = rel.join(entry.file_name());
        out.push(path.to_string_lossy().into_owned());
        if entry.file_type()?.is_dir() {
            list_tree(root, &path, out)?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(list: &[&str]) -> Vec<String> {
        list.iter().map(|s| (*s).to_owned()).collect()
    }

    #[test]
    fn module_file_names() {
        assert_eq!(module_file_name("can-raw.ko"), Some(("can-raw", Compression::None)));
        assert_eq!(module_file_name("9p.ko.xz"), Some(("9p", Compression::Xz)));
        assert_eq!(module_file_name("vcan.ko.zst"), Some(("vcan", Compression::Zstd)));
        assert_eq!(module_file_name("virtio.ko.gz"), Some(("virtio", Compression::Gzip)));
        assert_eq!(module_file_name("modules.dep"), None);
        assert_eq!(module_file_name("vmlinuz"), None);
    }

    /// `depends=` as Debian's 6.1.0-58-amd64 modules declare them.
    fn debian_6_1_depends(name: &str) -> Vec<String> {
        let deps: &[&str] = match name {
            "can-raw" | "can-bcm" | "can-gw" | "can-isotp" => &["can"],
            "vcan" | "vxcan" => &["can-dev"],
            "virtio" => &["virtio_ring"],
            "virtio_pci" => &["virtio_ring", "virtio_pci_modern_dev", "virtio_pci_legacy_dev", "virtio"],
            "9pnet_virtio" => &["virtio", "9pnet", "virtio_ring"],
            "fscache" => &["netfs"],
            "9p" => &["9pnet", "fscache", "netfs"],
            _ => &[],
        };
        names(deps)
    }

    fn check_order(order: &[&str], expected: Result<(), &str>) {
        let modules: Vec<(String, Vec<String>)> =
            order.iter().map(|name| ((*name).to_owned(), debian_6_1_depends(name))).collect();
        assert_eq!(check_load_order(&modules), expected.map_err(str::to_owned), "order {order:?}");
    }

    #[test]
    fn the_documented_module_order_satisfies_the_kernels_dependencies() {
        let all: Vec<&str> = REQUIRED_MODULES.iter().chain(&OPTIONAL_MODULES).copied().collect();
        check_order(&all, Ok(()));
        check_order(&REQUIRED_MODULES, Ok(()));
    }

    #[test]
    fn a_wrong_module_order_is_reported() {
        check_order(&["virtio", "virtio_ring"], Err("virtio needs virtio_ring, which is loaded after it"));
        check_order(&["can", "vcan"], Err("vcan needs can_dev, which is not in the initramfs"));
        check_order(&["can_dev", "vcan"], Ok(()));
    }

    #[test]
    fn virtio_ring_loads_before_virtio() {
        let position = |name| REQUIRED_MODULES.iter().position(|m| *m == name).unwrap();
        assert!(position("virtio_ring") < position("virtio"));
        assert!(position("9pnet_virtio") < position("9p"));
    }

    #[test]
    fn modinfo_is_read_from_raw_module_bytes() {
        let ko = b"\x7fELF junk\0license=GPL\0depends=virtio,9pnet,virtio_ring\0name=9pnet_virtio\0";
        assert_eq!(modinfo_field(ko, "depends").as_deref(), Some("virtio,9pnet,virtio_ring"));
        assert_eq!(modinfo_field(ko, "name").as_deref(), Some("9pnet_virtio"));
        assert_eq!(modinfo_field(b"\0depends=\0", "depends").as_deref(), Some(""));
        assert_eq!(modinfo_field(b"nothing here", "depends"), None);
    }

    #[test]
    fn init_script_loads_modules_in_order_and_runs_the_job_in_the_chroot() {
        let script = init_script(&names(&["can", "vcan", "9p"]), &names(&["can-gw"]));
        assert!(script.starts_with("#!/bin/sh\n"));
        assert!(script.contains("for m in can vcan 9p; do\n    insmod \"/modules/$m.ko\" || die"));
        assert!(script.contains("for m in can-gw; do\n    insmod \"/modules/$m.ko\" || say"));
        assert!(script.contains("mount9p host /mnt \",ro,cache=loose\""));
        assert!(script.contains("mount9p results /results \"\""));
        assert!(script.contains("ip link add dev \"$i\" type vcan && ip link set \"$i\" mtu 72 up"));
        assert!(script.contains("env -i /bin/chroot /mnt /bin/sh \"$TAU_HIL_JOB\""));
        assert!(script.contains("mount -t tmpfs -o mode=1777 tmpfs /mnt/dev/shm"));
        assert!(script.trim_end().ends_with("poweroff -f\nsleep 10"));
        // The shares are mounted before guest.conf is read, and the chroot is set up before the job.
        let at = |needle: &str| script.find(needle).unwrap_or_else(|| panic!("{needle} missing"));
        assert!(at("mount9p results") < at(". /results/.hil/guest.conf"));
        assert!(at("mount -o bind /dev /mnt/dev") < at(MARK_JOB_START));
        assert!(at(MARK_JOB_START) < at("env -i /bin/chroot"));
        assert!(at("env -i /bin/chroot") < at("exit_code.partial"));
    }

    #[test]
    fn init_script_uses_only_linked_applets() {
        let script = init_script(&names(&REQUIRED_MODULES), &[]);
        let builtins = [
            "export", "exec", "for", "do", "done", "if", "then", "fi", "while", "return", "[", "n=0", "n=$((n",
            "rc=$?", ".",
        ];
        for line in script.lines().map(str::trim).filter(|l| !l.is_empty() && !l.starts_with('#')) {
            let first = line.split_whitespace().next().unwrap();
            let known = APPLETS.contains(&first)
                || builtins.iter().any(|b| first.starts_with(b))
                || first.ends_with("()")
                || ["say", "die", "mount9p", "||", "}"].contains(&first);
            assert!(known, "/init calls {first:?}, which is no linked applet or builtin: {line}");
        }
    }

    #[test]
    fn fnv_hash_is_stable() {
        assert_eq!(Fnv64::new().hex(), "cbf29ce484222325");
        let ab_c = Fnv64::new().update(b"ab").update(b"c").hex();
        let a_bc = Fnv64::new().update(b"a").update(b"bc").hex();
        assert_ne!(ab_c, a_bc);
        assert_eq!(ab_c, Fnv64::new().update(b"ab").update(b"c").hex());
    }
}
