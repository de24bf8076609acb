//! Debian packaging for the guest harness: which host packages it needs, installing the missing
//! ones, resolving the kernel that `linux-image-amd64` currently points to, and downloading it.
//!
//! Not here: unpacking the kernel or building the initramfs (`initramfs`), caching (`guest`).

use std::cell::Cell;
use std::fs;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, anyhow, bail};

use super::exec::Exec;

/// The host packages the harness uses, each with the file it must provide.
pub(super) const HOST_PACKAGES: [(&str, &str); 4] = [
    ("qemu-system-x86", "/usr/bin/qemu-system-x86_64"),
    ("busybox-static", "/bin/busybox"),
    ("cpio", "/usr/bin/cpio"),
    ("can-utils", "/usr/bin/candump"),
];

/// The meta package whose dependency names the current stock kernel.
pub(super) const KERNEL_META_PACKAGE: &str = "linux-image-amd64";

const QUERY_TIMEOUT: Duration = Duration::from_secs(60);
const UPDATE_TIMEOUT: Duration = Duration::from_secs(600);
const INSTALL_TIMEOUT: Duration = Duration::from_secs(1200);
const DOWNLOAD_TIMEOUT: Duration = Duration::from_secs(900);

/// A concrete kernel image package, e.g. `linux-image-6.1.0-58-amd64` at `6.1.194-1`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(super) struct KernelPackage {
    pub(super) name: String,
    pub(super) version: String,
}

impl KernelPackage {
    /// The kernel release (`uname -r`, the `lib/modules/` folder name), e.g. `6.1.0-58-amd64`.
    pub(super) fn release(&self) -> &str {
        self.name.strip_prefix("linux-image-").unwrap_or(&self.name)
    }

    /// The cache key: release and package version, safe as a file name.
    pub(super) fn cache_key(&self) -> String {
        let key = format!("{}_{}", self.release(), self.version);
        key.chars().map(|c| if c.is_ascii_alphanumeric() || "._-+".contains(c) { c } else { '_' }).collect()
    }
}

/// apt with `apt-get update` run at most once per process, and only when something needs it.
pub(super) struct Apt {
    updated: Cell<bool>,
}

impl Apt {
    pub(super) fn new() -> Apt {
        Apt { updated: Cell::new(false) }
    }

    /// Whether this process ran `apt-get update` already.
    pub(super) fn updated(&self) -> bool {
        self.updated.get()
    }

    /// Runs `apt-get update` unless this process already did.
    pub(super) fn update_once(&self) -> Result<()> {
        if self.updated.get() {
            return Ok(());
        }
        eprintln!("hil: apt-get update (once) ...");
        apt_get(UPDATE_TIMEOUT)
            .arg("update")
            .run()
            .map_err(|e| with_hint(e, "apt-get update failed: is the Debian archive reachable and are you root?"))?;
        self.updated.set(true);
        Ok(())
    }

    /// Installs whichever of [`HOST_PACKAGES`] are not installed yet.
    pub(super) fn ensure_host_packages(&self) -> Result<()> {
        let names: Vec<&str> = HOST_PACKAGES.iter().map(|(name, _)| *name).collect();
        let query = Exec::new("dpkg-query", QUERY_TIMEOUT)
            .args(["-W", "-f=${Package} ${db:Status-Abbrev}\\n"])
            .args(&names)
            .run_unchecked()?;
        let missing = missing_packages(&query.stdout_text(), &names);
        if missing.is_empty() {
            return Ok(());
        }
        eprintln!("hil: installing {} (apt-get install) ...", missing.join(" "));
        self.update_once()?;
        apt_get(INSTALL_TIMEOUT).args(["install", "-y", "--no-install-recommends"]).args(&missing).run().map_err(
            |e| {
                let hint = format!(
                    "installing the guest harness's host packages failed; as root, try: \
                     apt-get update && apt-get install --no-install-recommends {}",
                    missing.join(" ")
                );
                with_hint(e, &hint)
            },
        )?;
        for (name, file) in HOST_PACKAGES {
            if !Path::new(file).exists() {
                bail!(
                    "package {name} is installed but {file} is missing: reinstall it (apt-get install --reinstall {name})"
                );
            }
        }
        Ok(())
    }

    /// [`Apt::resolve_kernel`], remembered in `memo` for as long as the package lists are unchanged.
    /// (`apt-cache` takes about a second per call where apt's binary cache is turned off, as here.)
    /// With `trust_memo` false it resolves afresh and rewrites the memo.
    pub(super) fn resolve_kernel_memo(&self, memo: &Path, trust_memo: bool) -> Result<KernelPackage> {
        let before = lists_stamp().filter(|_| trust_memo);
        if let (Some(stamp), Ok(text)) = (&before, fs::read_to_string(memo))
            && let Some(kernel) = parse_memo(&text, stamp)
        {
            return Ok(kernel);
        }
        let kernel = self.resolve_kernel()?;
        // An `apt-get update` during resolution changes the stamp; record the one that now holds.
        if let Some(stamp) = lists_stamp() {
            // Only a speed-up: failing to write it changes nothing else.
            let _ = fs::write(memo, memo_text(&stamp, &kernel));
        }
        Ok(kernel)
    }

    /// The kernel package that [`KERNEL_META_PACKAGE`]'s candidate version depends on.
    pub(super) fn resolve_kernel(&self) -> Result<KernelPackage> {
        match self.try_resolve_kernel() {
            Ok(kernel) => Ok(kernel),
            Err(first) if !self.updated.get() => {
                eprintln!("hil: could not resolve the kernel from the local package lists ({first:#}); updating them");
                self.update_once()?;
                self.try_resolve_kernel()
            }
            Err(err) => Err(err),
        }
    }

    fn try_resolve_kernel(&self) -> Result<KernelPackage> {
        let meta = apt_cache_show(KERNEL_META_PACKAGE)?;
        let (name, version) = match kernel_dependency(&meta, KERNEL_META_PACKAGE) {
            Some(found) => found,
            None => {
                // Some apt versions fold or reorder the stanza; `depends` lists relations one a line.
                let depends =
                    Exec::new("apt-cache", QUERY_TIMEOUT).args(["depends", KERNEL_META_PACKAGE]).run()?.stdout_text();
                let name = kernel_from_depends(&depends, KERNEL_META_PACKAGE).ok_or_else(|| {
                    anyhow!(
                        "neither `apt-cache show` nor `apt-cache depends` of {KERNEL_META_PACKAGE} \
                         names a linux-image-<release>-amd64 package"
                    )
                })?;
                (name, None)
            }
        };
        let version = match version {
            Some(version) => version,
            None => {
                let image = apt_cache_show(&name)?;
                stanza_field(&image, "Version")
                    .ok_or_else(|| anyhow!("`apt-cache show {name}` has no Version field"))?
            }
        };
        Ok(KernelPackage { name, version })
    }

    /// Downloads `kernel`'s .deb into `dir` and returns its path.
    pub(super) fn download(&self, kernel: &KernelPackage, dir: &Path) -> Result<PathBuf> {
        let spec = format!("{}={}", kernel.name, kernel.version);
        download_into(&spec, dir).map_err(|e| {
            with_hint(e, &format!("could not download {spec}; check that the Debian archive is reachable"))
        })?;
        find_deb(dir, &kernel.name)
    }
}

/// Changes whenever apt's package lists or its configuration change: the modification times of
/// the folders that `apt-get update` and a change of sources or pins write to.
fn lists_stamp() -> Option<String> {
    let mut stamp = String::new();
    for dir in ["/var/lib/apt/lists", "/etc/apt", "/etc/apt/sources.list.d", "/etc/apt/preferences.d"] {
        let modified = fs::metadata(dir).and_then(|m| m.modified()).ok();
        let since_epoch = modified.and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok());
        match since_epoch {
            Some(d) => stamp.push_str(&format!("{dir}={}.{:09} ", d.as_secs(), d.subsec_nanos())),
            None if dir == "/var/lib/apt/lists" => return None,
            None => stamp.push_str(&format!("{dir}=none ")),
        }
    }
    Some(stamp.trim_end().to_owned())
}

fn memo_text(stamp: &str, kernel: &KernelPackage) -> String {
    format!("{stamp}\n{} {}\n", kernel.name, kernel.version)
}

/// The kernel remembered in a memo written under `stamp`; `None` if the stamp differs.
fn parse_memo(text: &str, stamp: &str) -> Option<KernelPackage> {
    let mut lines = text.lines();
    if lines.next()? != stamp {
        return None;
    }
    let (name, version) = lines.next()?.split_once(' ')?;
    let plausible = name.starts_with("linux-image-") && !version.is_empty() && !version.contains(' ');
    plausible.then(|| KernelPackage { name: name.to_owned(), version: version.to_owned() })
}

fn apt_get(timeout: Duration) -> Exec {
    Exec::new("apt-get", timeout)
        .env("DEBIAN_FRONTEND", "noninteractive")
        .args(["-q", "-o", "DPkg::Lock::Timeout=300", "-o", "Dpkg::Options::=--force-confdef"])
        .args(["-o", "Dpkg::Options::=--force-confold"])
}

fn apt_cache_show(package: &str) -> Result<String> {
    let done = Exec::new("apt-cache", QUERY_TIMEOUT)
        .args(["show", "--no-all-versions", package])
        .run()
        .with_context(|| format!("apt-cache does not know {package}"))?;
    Ok(done.stdout_text())
}

fn download_into(spec: &str, dir: &Path) -> Result<()> {
    // `_apt` cannot write to a root-owned cache folder; download as root instead of warning about it.
    Exec::new("apt-get", DOWNLOAD_TIMEOUT)
        .args(["-q", "-o", "APT::Sandbox::User=root", "download", spec])
        .current_dir(dir)
        .run()
        .map(drop)
}

fn find_deb(dir: &Path, package: &str) -> Result<PathBuf> {
    let prefix = format!("{package}_");
    for entry in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let path = entry?.path();
        let file_name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        if file_name.starts_with(&prefix) && file_name.ends_with(".deb") {
            return Ok(path);
        }
    }
    bail!("apt-get download reported success but left no {prefix}*.deb in {}", dir.display())
}

fn with_hint(err: anyhow::Error, hint: &str) -> anyhow::Error {
    err.context(hint.to_owned())
}

/// The packages of `wanted` that `dpkg-query -W -f='${Package} ${db:Status-Abbrev}\n'` does not
/// report as installed (`ii`). Packages dpkg has never heard of are not in its output at all.
pub(super) fn missing_packages(dpkg_query_output: &str, wanted: &[&str]) -> Vec<String> {
    wanted
        .iter()
        .filter(|name| {
            !dpkg_query_output.lines().any(|line| {
                let mut words = line.split_whitespace();
                words.next() == Some(**name) && words.next() == Some("ii")
            })
        })
        .map(|name| (*name).to_owned())
        .collect()
}

/// The value of `field` in the first stanza of `apt-cache show` output, continuation lines folded.
pub(super) fn stanza_field(show_output: &str, field: &str) -> Option<String> {
    let mut value: Option<String> = None;
    for line in show_output.lines() {
        if line.trim().is_empty() {
            break;
        }
        if let Some(current) = value.as_mut() {
            if line.starts_with(' ') || line.starts_with('\t') {
                current.push(' ');
                current.push_str(line.trim());
                continue;
            }
            break;
        }
        if let Some((key, rest)) = line.split_once(':')
            && key == field
        {
            value = Some(rest.trim().to_owned());
        }
    }
    value
}

/// The concrete kernel image that a meta package's stanza depends on: its name and, when the
/// dependency pins it with `(= …)`, its version.
pub(super) fn kernel_dependency(show_output: &str, meta: &str) -> Option<(String, Option<String>)> {
    let depends = stanza_field(show_output, "Depends")?;
    let flavour = meta.strip_prefix("linux-image-")?;
    depends.split([',', '|']).find_map(|relation| {
        let relation = relation.trim();
        let (name, constraint) = match relation.split_once('(') {
            Some((name, rest)) => (name.trim(), Some(rest.trim_end_matches(')').trim())),
            None => (relation, None),
        };
        let is_concrete_image = name != meta
            && name.starts_with("linux-image-")
            && name.ends_with(&format!("-{flavour}"))
            && name.as_bytes().get("linux-image-".len()).is_some_and(u8::is_ascii_digit);
        if !is_concrete_image {
            return None;
        }
        let version = constraint.and_then(|c| c.strip_prefix('=')).map(|v| v.trim().to_owned());
        Some((name.to_owned(), version))
    })
}

/// The concrete kernel image named in `apt-cache depends <meta>` output (`  Depends: <name>`).
pub(super) fn kernel_from_depends(depends_output: &str, meta: &str) -> Option<String> {
    let flavour = meta.strip_prefix("linux-image-")?;
    depends_output.lines().find_map(|line| {
        let line = line.trim().trim_start_matches('|');
        let name = line.strip_prefix("Depends:")?.trim();
        let concrete =
            name.starts_with("linux-image-") && name.ends_with(&format!("-{flavour}")) && !name.starts_with('<');
        concrete.then(|| name.to_owned())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `apt-cache show --no-all-versions linux-image-amd64` on Debian 12, December 2026.
    const SHOW_META: &str = "\
Package: linux-image-amd64
Source: linux-signed-amd64 (6.1.194+1)
Version: 6.1.194-1
Installed-Size: 13
Maintainer: Debian Kernel Team <debian-kernel@lists.debian.org>
Architecture: amd64
Provides: linux-image-generic, linux-latest-modules-6.1.0-58-amd64, virtualbox-guest-modules, wireguard-modules (= 1.0.0)
Depends: linux-image-6.1.0-58-amd64 (= 6.1.194-1)
Description: Linux for 64-bit PCs (meta-package)
Section: kernel
Priority: optional
Filename: pool/updates/main/l/linux-signed-amd64/linux-image-amd64_6.1.194-1_amd64.deb

Package: linux-image-amd64
Version: 6.1.176-1
Depends: linux-image-6.1.0-50-amd64 (= 6.1.176-1)
";

    /// `apt-cache depends linux-image-amd64` on the same machine.
    const DEPENDS_META: &str = "linux-image-amd64\n  Depends: linux-image-6.1.0-58-amd64\n";

    fn check_dependency(show: &str, meta: &str, expected: Option<(&str, Option<&str>)>) {
        let got = kernel_dependency(show, meta);
        let got = got.as_ref().map(|(n, v)| (n.as_str(), v.as_deref()));
        assert_eq!(got, expected, "resolving {meta} from:\n{show}");
    }

    #[test]
    fn the_candidate_stanza_names_the_kernel_and_its_version() {
        check_dependency(SHOW_META, "linux-image-amd64", Some(("linux-image-6.1.0-58-amd64", Some("6.1.194-1"))));
    }

    #[test]
    fn dependency_variants() {
        // No version pin: the version is looked up separately.
        check_dependency(
            "Package: linux-image-amd64\nDepends: linux-image-6.1.0-58-amd64\n",
            "linux-image-amd64",
            Some(("linux-image-6.1.0-58-amd64", None)),
        );
        // Folded continuation line, unrelated first dependency, alternatives.
        check_dependency(
            "Package: linux-image-amd64\nDepends: initramfs-tools | linux-initramfs-tool,\n linux-image-6.12.9-amd64 (= 6.12.9-1)\nSection: kernel\n",
            "linux-image-amd64",
            Some(("linux-image-6.12.9-amd64", Some("6.12.9-1"))),
        );
        // The RT flavour must not pick up a plain amd64 image and vice versa.
        check_dependency(
            "Package: linux-image-rt-amd64\nDepends: linux-image-6.1.0-58-rt-amd64 (= 6.1.194-1)\n",
            "linux-image-rt-amd64",
            Some(("linux-image-6.1.0-58-rt-amd64", Some("6.1.194-1"))),
        );
        // Nothing usable.
        check_dependency("Package: linux-image-amd64\nDepends: linux-image-generic\n", "linux-image-amd64", None);
        check_dependency("", "linux-image-amd64", None);
    }

    #[test]
    fn fields_come_from_the_first_stanza_only() {
        assert_eq!(stanza_field(SHOW_META, "Version").as_deref(), Some("6.1.194-1"));
        assert_eq!(stanza_field(SHOW_META, "Missing"), None);
        assert_eq!(stanza_field("Package: a\n\nVersion: 2\n", "Version"), None);
    }

    #[test]
    fn depends_output_names_the_kernel() {
        assert_eq!(
            kernel_from_depends(DEPENDS_META, "linux-image-amd64").as_deref(),
            Some("linux-image-6.1.0-58-amd64")
        );
        assert_eq!(kernel_from_depends("linux-image-amd64\n  Depends: <linux-image-x>\n", "linux-image-amd64"), None);
    }

    #[test]
    fn cache_key_and_release() {
        let kernel = KernelPackage { name: "linux-image-6.1.0-58-amd64".into(), version: "6.1.194-1".into() };
        assert_eq!(kernel.release(), "6.1.0-58-amd64");
        assert_eq!(kernel.cache_key(), "6.1.0-58-amd64_6.1.194-1");
        let epoch = KernelPackage { name: "linux-image-6.1.0-58-amd64".into(), version: "1:6.1~rc1".into() };
        assert_eq!(epoch.cache_key(), "6.1.0-58-amd64_1_6.1_rc1");
    }

    #[test]
    fn the_memo_holds_only_while_the_lists_are_unchanged() {
        let kernel = KernelPackage { name: "linux-image-6.1.0-58-amd64".into(), version: "6.1.194-1".into() };
        let stamp = "/var/lib/apt/lists=1765640000.000000001 /etc/apt=1.000000000";
        let text = memo_text(stamp, &kernel);
        assert_eq!(parse_memo(&text, stamp), Some(kernel));
        assert_eq!(parse_memo(&text, "/var/lib/apt/lists=1765649999.000000001 /etc/apt=1.000000000"), None);
        assert_eq!(parse_memo(&format!("{stamp}\ngarbage\n"), stamp), None);
        assert_eq!(parse_memo("", stamp), None);
    }

    #[test]
    fn missing_packages_from_dpkg_query() {
        let output = "busybox-static ii \ncpio un \nqemu-system-x86 ii \n";
        let wanted = ["qemu-system-x86", "busybox-static", "cpio", "can-utils"];
        assert_eq!(missing_packages(output, &wanted), vec!["cpio", "can-utils"]);
        assert_eq!(missing_packages("", &wanted).len(), 4);
    }
}
