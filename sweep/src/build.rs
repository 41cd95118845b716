//! Which build wrote a result: the crate version and an id of the running
//! binary, so that shards of two builds of one version do not merge.
//!
//! The id is the binary's GNU build id (`.note.gnu.build-id`: the linker's
//! hash of what it linked; read from the ELF program headers, a few
//! kilobytes), else a hash of the whole binary (FNV-1a 64 over its bytes).

use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// `orchestrator 0.1.0 (build 66e5cd05…)`: computed once per process.
pub fn tool_version() -> String {
    static V: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    V.get_or_init(|| {
        let build = std::env::current_exe()
            .and_then(|exe| build_id(&exe))
            .unwrap_or_else(|e| format!("unknown: the binary cannot be read: {e}"));
        format!("orchestrator {} (build {build})", env!("CARGO_PKG_VERSION"))
    })
    .clone()
}

/// The GNU build id of the ELF file `path` in hex, else `fnv1a-` and the
/// hash of its bytes.
pub fn build_id(path: &Path) -> std::io::Result<String> {
    let mut f = std::fs::File::open(path)?;
    if let Some(id) = gnu_build_id(&mut f)? {
        return Ok(id.iter().map(|b| format!("{b:02x}")).collect());
    }
    let mut bytes = Vec::new();
    f.seek(SeekFrom::Start(0))?;
    f.read_to_end(&mut bytes)?;
    Ok(format!("fnv1a-{:016x}", fnv1a(&bytes)))
}

/// FNV-1a, 64 bits.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// The `NT_GNU_BUILD_ID` note of a little-endian 64-bit ELF file, if it has one.
fn gnu_build_id(f: &mut std::fs::File) -> std::io::Result<Option<Vec<u8>>> {
    let mut h = [0u8; 64];
    if f.read_exact(&mut h).is_err() || &h[..6] != b"\x7fELF\x02\x01" {
        return Ok(None);
    }
    let u16_at = |b: &[u8], o: usize| u16::from_le_bytes([b[o], b[o + 1]]) as u64;
    let u32_at = |b: &[u8], o: usize| u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
    let u64_at = |b: &[u8], o: usize| {
        let mut a = [0u8; 8];
        a.copy_from_slice(&b[o..o + 8]);
        u64::from_le_bytes(a)
    };
    let (phoff, phentsize, phnum) = (u64_at(&h, 32), u16_at(&h, 54), u16_at(&h, 56));
    if phentsize < 56 || phnum > 256 {
        return Ok(None);
    }
    let mut ph = vec![0u8; (phentsize * phnum) as usize];
    f.seek(SeekFrom::Start(phoff))?;
    f.read_exact(&mut ph)?;
    for p in ph.chunks(phentsize as usize) {
        // PT_NOTE segments, each a list of (namesz, descsz, type, name, desc), 4-aligned.
        let (off, size) = (u64_at(p, 8), u64_at(p, 32));
        if u32_at(p, 0) != 4 || size > 1 << 16 {
            continue;
        }
        let mut notes = vec![0u8; size as usize];
        f.seek(SeekFrom::Start(off))?;
        f.read_exact(&mut notes)?;
        let mut i = 0usize;
        while i + 12 <= notes.len() {
            let namesz = u32_at(&notes, i) as usize;
            let descsz = u32_at(&notes, i + 4) as usize;
            let name = i + 12;
            let desc = name + namesz.div_ceil(4) * 4;
            if desc + descsz > notes.len() {
                break;
            }
            if u32_at(&notes, i + 8) == 3 && &notes[name..name + namesz] == b"GNU\0" {
                return Ok(Some(notes[desc..desc + descsz].to_vec()));
            }
            i = desc + descsz.div_ceil(4) * 4;
        }
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_build_id_is_the_one_readelf_shows_and_differs_from_another_binary() {
        let exe = std::env::current_exe().expect("test binary");
        let id = build_id(&exe).expect("readable");
        let o = std::process::Command::new("readelf")
            .args(["-n", exe.to_str().expect("utf8")])
            .output()
            .expect("readelf (binutils)");
        let text = String::from_utf8_lossy(&o.stdout).into_owned();
        let line = text
            .lines()
            .find(|l| l.contains("Build ID:"))
            .expect("a build id");
        assert_eq!(line.split_whitespace().last(), Some(id.as_str()), "{text}");
        // A file that is not ELF gets the hash of its bytes.
        let dir = std::env::temp_dir().join(format!("build-id-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let other = dir.join("not-elf");
        std::fs::write(&other, b"#!/bin/sh\n").expect("write");
        let h = build_id(&other).expect("readable");
        assert_eq!(h, format!("fnv1a-{:016x}", fnv1a(b"#!/bin/sh\n")));
        assert_ne!(h, id);
        let _ = std::fs::remove_dir_all(&dir);
        assert!(tool_version().starts_with("orchestrator "));
    }
}
