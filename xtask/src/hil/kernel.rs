//! Turning Debian's compressed `vmlinuz` (a bzImage) into the uncompressed `vmlinux` ELF that qemu
//! boots directly through its PVH entry point.
//!
//! Why: under TCG the kernel's own decompressor (xz, in Debian's build) takes 4 to 6 s of every boot;
//! decompressing once on the host at prepare time removes that from each run. A kernel without a PVH
//! entry note, or a payload this code cannot unpack, falls back to booting the bzImage as is.
//!
//! Not here: getting the kernel package (`apt`), where the result is cached (`guest`).

use std::fs;
use std::ops::Range;
use std::path::Path;
use std::time::Duration;

use anyhow::{Context, Result, bail, ensure};

use super::exec::Exec;

/// Xen ELF note type of the 32-bit PVH entry point (`XEN_ELFNOTE_PHYS32_ENTRY`), which qemu needs
/// to boot an ELF kernel.
const XEN_ELFNOTE_PHYS32_ENTRY: u32 = 18;

/// Compression of a bzImage payload, told by its magic bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Payload {
    Xz,
    Gzip,
    Zstd,
}

impl Payload {
    fn tool(self) -> &'static str {
        match self {
            Payload::Xz => "xz",
            Payload::Gzip => "gzip",
            Payload::Zstd => "zstd",
        }
    }
}

fn le_u16(bytes: &[u8], at: usize) -> Option<u16> {
    Some(u16::from_le_bytes(bytes.get(at..at + 2)?.try_into().ok()?))
}

fn le_u32(bytes: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(bytes.get(at..at + 4)?.try_into().ok()?))
}

fn le_u64(bytes: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(bytes.get(at..at + 8)?.try_into().ok()?))
}

/// Where the compressed kernel sits in a bzImage, without the 4-byte size the kernel build appends
/// to it, plus that size (of the decompressed ELF) and the compression.
pub(super) fn bzimage_payload(image: &[u8]) -> Result<(Range<usize>, u32, Payload)> {
    ensure!(image.get(0x202..0x206) == Some(b"HdrS"), "no bzImage header (HdrS) at 0x202");
    let protocol = le_u16(image, 0x206).context("truncated header")?;
    ensure!(protocol >= 0x208, "boot protocol {protocol:#x} has no payload fields (needs 2.08)");
    let setup_sects = match image[0x1f1] {
        0 => 4,
        n => usize::from(n),
    };
    let protected_mode = (setup_sects + 1) * 512;
    let offset = le_u32(image, 0x248).context("truncated header")? as usize;
    let length = le_u32(image, 0x24c).context("truncated header")? as usize;
    let start = protected_mode + offset;
    ensure!(length > 4 && start + length <= image.len(), "payload {start}+{length} lies outside the file");
    let size_at = start + length - 4;
    let size = le_u32(image, size_at).context("truncated payload")?;
    let head = &image[start..size_at];
    let payload = if head.starts_with(&[0xfd, b'7', b'z', b'X', b'Z', 0]) {
        Payload::Xz
    } else if head.starts_with(&[0x1f, 0x8b]) {
        Payload::Gzip
    } else if head.starts_with(&[0x28, 0xb5, 0x2f, 0xfd]) {
        Payload::Zstd
    } else {
        bail!("payload compression not handled (magic {:02x?})", &head[..head.len().min(6)]);
    };
    Ok((start..size_at, size, payload))
}

/// Whether `elf` is a 64-bit little-endian ELF with a PVH entry note in a `PT_NOTE` segment.
pub(super) fn has_pvh_note(elf: &[u8]) -> bool {
    pvh_note(elf).unwrap_or(false)
}

fn pvh_note(elf: &[u8]) -> Option<bool> {
    const PT_NOTE: u32 = 4;
    if elf.get(..6)? != [0x7f, b'E', b'L', b'F', 2, 1] {
        return Some(false);
    }
    let phoff = usize::try_from(le_u64(elf, 0x20)?).ok()?;
    let phentsize = usize::from(le_u16(elf, 0x36)?);
    let phnum = usize::from(le_u16(elf, 0x38)?);
    for i in 0..phnum {
        let ph = phoff + i * phentsize;
        if le_u32(elf, ph)? != PT_NOTE {
            continue;
        }
        let offset = usize::try_from(le_u64(elf, ph + 8)?).ok()?;
        let size = usize::try_from(le_u64(elf, ph + 32)?).ok()?;
        let notes = elf.get(offset..offset.checked_add(size)?)?;
        let mut at = 0;
        // Each note: namesz, descsz, type, then name and desc, each padded to 4 bytes.
        while at + 12 <= notes.len() {
            let namesz = le_u32(notes, at)? as usize;
            let descsz = le_u32(notes, at + 4)? as usize;
            let kind = le_u32(notes, at + 8)?;
            let name = notes.get(at + 12..at + 12 + namesz)?;
            if name == b"Xen\0" && kind == XEN_ELFNOTE_PHYS32_ENTRY {
                return Some(true);
            }
            at += 12 + namesz.next_multiple_of(4) + descsz.next_multiple_of(4);
        }
    }
    Some(false)
}

/// Writes the uncompressed, PVH-bootable kernel in `bzimage` to `vmlinux`, using `scratch` (a
/// folder) for the payload. Fails, leaving no `vmlinux`, if any step does not hold.
pub(super) fn extract_vmlinux(bzimage: &Path, scratch: &Path, vmlinux: &Path) -> Result<()> {
    let image = fs::read(bzimage).with_context(|| format!("reading {}", bzimage.display()))?;
    let (range, size, payload) = bzimage_payload(&image)?;
    let compressed = scratch.join("vmlinux.payload");
    fs::write(&compressed, &image[range])?;
    let out = fs::File::create(vmlinux).with_context(|| format!("creating {}", vmlinux.display()))?;
    let result = Exec::new(payload.tool(), Duration::from_secs(300)).arg("-dc").arg(&compressed).stdout_file(out).run();
    fs::remove_file(&compressed)?;
    let checked = result.and_then(|_| {
        let elf = fs::read(vmlinux)?;
        ensure!(elf.len() == size as usize, "decompressed {} bytes, the bzImage says {size}", elf.len());
        ensure!(has_pvh_note(&elf), "the kernel has no PVH entry note (CONFIG_PVH)");
        Ok(())
    });
    if checked.is_err() {
        let _ = fs::remove_file(vmlinux);
    }
    checked
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bzImage-shaped buffer: 2 setup sectors after the boot sector, the payload at `offset`.
    fn bzimage(protocol: u16, offset: u32, payload: &[u8], size: u32) -> Vec<u8> {
        let setup_sects = 2u8;
        let pm = (usize::from(setup_sects) + 1) * 512;
        let mut image = vec![0u8; pm + offset as usize];
        image[0x1f1] = setup_sects;
        image[0x202..0x206].copy_from_slice(b"HdrS");
        image[0x206..0x208].copy_from_slice(&protocol.to_le_bytes());
        image[0x248..0x24c].copy_from_slice(&offset.to_le_bytes());
        image[0x24c..0x250].copy_from_slice(&(payload.len() as u32 + 4).to_le_bytes());
        image.extend_from_slice(payload);
        image.extend_from_slice(&size.to_le_bytes());
        image.extend_from_slice(b"trailer");
        image
    }

    #[test]
    fn the_payload_is_found_without_its_size_suffix() {
        let xz = [0xfd, b'7', b'z', b'X', b'Z', 0, 1, 2, 3];
        let image = bzimage(0x20f, 100, &xz, 65_907_448);
        let (range, size, payload) = bzimage_payload(&image).unwrap();
        assert_eq!(&image[range], &xz);
        assert_eq!(size, 65_907_448);
        assert_eq!(payload, Payload::Xz);
        let gz = bzimage(0x20f, 0, &[0x1f, 0x8b, 8, 0], 10);
        assert_eq!(bzimage_payload(&gz).unwrap().2, Payload::Gzip);
    }

    #[test]
    fn what_is_no_usable_bzimage_is_an_error() {
        assert!(bzimage_payload(&[0u8; 1024]).is_err());
        let old = bzimage(0x207, 0, &[0x1f, 0x8b], 10);
        assert!(format!("{:#}", bzimage_payload(&old).unwrap_err()).contains("2.08"));
        let lz4 = bzimage(0x20f, 0, &[0x02, 0x21, 0x4c, 0x18], 10);
        assert!(bzimage_payload(&lz4).is_err());
        let mut short = bzimage(0x20f, 0, &[0x1f, 0x8b], 10);
        short.truncate(0x600);
        assert!(bzimage_payload(&short).is_err());
    }

    /// A minimal ELF64 with one PT_NOTE segment holding `notes` (name, type).
    fn elf_with_notes(notes: &[(&[u8], u32)]) -> Vec<u8> {
        let mut body = Vec::new();
        for (name, kind) in notes {
            body.extend_from_slice(&(name.len() as u32).to_le_bytes());
            body.extend_from_slice(&4u32.to_le_bytes());
            body.extend_from_slice(&kind.to_le_bytes());
            body.extend_from_slice(name);
            body.resize(body.len().next_multiple_of(4), 0);
            body.extend_from_slice(&[0x50, 0x08, 0, 1]);
        }
        let mut elf = vec![0u8; 64 + 56];
        elf[..6].copy_from_slice(&[0x7f, b'E', b'L', b'F', 2, 1]);
        elf[0x20..0x28].copy_from_slice(&64u64.to_le_bytes());
        elf[0x36..0x38].copy_from_slice(&56u16.to_le_bytes());
        elf[0x38..0x3a].copy_from_slice(&1u16.to_le_bytes());
        let ph = 64;
        elf[ph..ph + 4].copy_from_slice(&4u32.to_le_bytes());
        elf[ph + 8..ph + 16].copy_from_slice(&120u64.to_le_bytes());
        elf[ph + 32..ph + 40].copy_from_slice(&(body.len() as u64).to_le_bytes());
        elf.extend_from_slice(&body);
        elf
    }

    #[test]
    fn the_pvh_note_is_found_among_other_notes() {
        assert!(has_pvh_note(&elf_with_notes(&[(b"Xen\0", 6), (b"GNU\0", 3), (b"Xen\0", 18)])));
        assert!(!has_pvh_note(&elf_with_notes(&[(b"Xen\0", 6), (b"GNU\0", 18)])));
        assert!(!has_pvh_note(b"\x7fELF\x01\x01 32-bit"));
        assert!(!has_pvh_note(b"MZ not an elf"));
        let mut truncated = elf_with_notes(&[(b"Xen\0", 18)]);
        truncated.truncate(130);
        assert!(!has_pvh_note(&truncated));
    }
}
