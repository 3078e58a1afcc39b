//! Frame authentication of protocol v3 (`crates/io/PROTOCOL.md`): a per-robot 128-bit key and
//! a SipHash-2-4 tag of 128 bits over each frame's header and payload, in both directions. The
//! key lives in a file of 32 hex digits that only its owner may read (mode 0600 or 0400).

use std::fs::OpenOptions;
use std::io::Write;
use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

use siphasher::sip128::SipHasher24;

/// Bytes of a frame's tag.
pub const TAG_LEN: usize = 16;

/// The robot's link key. Its bytes never leave this type (its `Debug` hides them).
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct LinkKey([u8; 16]);

impl std::fmt::Debug for LinkKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("LinkKey(..)")
    }
}

/// Why a key file was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    #[error("key file {path}: {reason}")]
    Read { path: PathBuf, reason: String },
    #[error("key file {path} has mode {mode:04o}: group or others may read it (chmod 600)")]
    Mode { path: PathBuf, mode: u32 },
    #[error("key file {path} is not a regular file")]
    NotAFile { path: PathBuf },
    #[error("key file {path} must hold 32 hex digits (16 bytes) and nothing else")]
    Format { path: PathBuf },
    #[error("key file {path} holds the all-zero key")]
    Zero { path: PathBuf },
    #[error("key file {path} exists: a key is never overwritten")]
    Exists { path: PathBuf },
    #[error("no entropy for a new key or session: {0}")]
    Entropy(String),
}

impl LinkKey {
    pub const fn from_bytes(bytes: [u8; 16]) -> LinkKey {
        LinkKey(bytes)
    }

    /// The tag of `bytes`; no allocation.
    pub fn tag(&self, bytes: &[u8]) -> [u8; TAG_LEN] {
        SipHasher24::new_with_key(&self.0).hash(bytes).as_bytes()
    }

    /// Whether `tag` is the tag of `bytes`, compared in time independent of where they differ.
    pub fn verify(&self, bytes: &[u8], tag: &[u8]) -> bool {
        let mine = self.tag(bytes);
        tag.len() == TAG_LEN && mine.iter().zip(tag).fold(0u8, |d, (a, b)| d | (a ^ b)) == 0
    }

    /// Read a key file: a regular file with no group or other permission bits, holding 32 hex
    /// digits and at most one trailing newline.
    pub fn load(path: &Path) -> Result<LinkKey, KeyError> {
        let read = |e: std::io::Error| KeyError::Read { path: path.to_owned(), reason: e.to_string() };
        let meta = std::fs::metadata(path).map_err(read)?;
        if !meta.is_file() {
            return Err(KeyError::NotAFile { path: path.to_owned() });
        }
        let mode = meta.permissions().mode() & 0o7777;
        if mode & 0o077 != 0 {
            return Err(KeyError::Mode { path: path.to_owned(), mode });
        }
        // A key file is 33 bytes; a longer one is refused before it is read whole.
        if meta.len() > 64 {
            return Err(KeyError::Format { path: path.to_owned() });
        }
        let text = std::fs::read(path).map_err(read)?;
        let digits = text.strip_suffix(b"\n").unwrap_or(&text);
        let key = parse_hex(digits).ok_or_else(|| KeyError::Format { path: path.to_owned() })?;
        if key == [0; 16] {
            return Err(KeyError::Zero { path: path.to_owned() });
        }
        Ok(LinkKey(key))
    }

    /// Write a new random key to `path` (created new, mode 0600) and return it.
    pub fn generate(path: &Path) -> Result<LinkKey, KeyError> {
        let mut key = [0u8; 16];
        getrandom::fill(&mut key).map_err(|e| KeyError::Entropy(e.to_string()))?;
        let mut file = OpenOptions::new().write(true).create_new(true).mode(0o600).open(path).map_err(|e| {
            if e.kind() == std::io::ErrorKind::AlreadyExists {
                KeyError::Exists { path: path.to_owned() }
            } else {
                KeyError::Read { path: path.to_owned(), reason: e.to_string() }
            }
        })?;
        let hex: String = key.iter().map(|b| format!("{b:02x}")).collect();
        writeln!(file, "{hex}")
            .and_then(|()| file.sync_all())
            .map_err(|e| KeyError::Read { path: path.to_owned(), reason: e.to_string() })?;
        Ok(LinkKey(key))
    }
}

/// A sender's session epoch: random, so that a restarted sender's frames are of a new session.
pub fn new_epoch() -> Result<u32, KeyError> {
    let mut b = [0u8; 4];
    getrandom::fill(&mut b).map_err(|e| KeyError::Entropy(e.to_string()))?;
    Ok(u32::from_le_bytes(b))
}

fn parse_hex(digits: &[u8]) -> Option<[u8; 16]> {
    if digits.len() != 32 {
        return None;
    }
    let mut key = [0u8; 16];
    for (out, pair) in key.iter_mut().zip(digits.chunks_exact(2)) {
        let s = std::str::from_utf8(pair).ok()?;
        *out = u8::from_str_radix(s, 16).ok()?;
    }
    Some(key)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("ballbot-auth-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
        dir
    }

    #[test]
    fn siphash_2_4_128_matches_the_reference_vectors() {
        // The reference implementation's vectors.h (vectors_sip128, github.com/veorq/SipHash):
        // key 00 01 .. 0f, the empty message and 00 01 .. 07.
        let key = LinkKey(std::array::from_fn(|i| i as u8));
        let msg: Vec<u8> = (0..8).collect();
        assert_eq!(
            key.tag(&[]),
            [0xa3, 0x81, 0x7f, 0x04, 0xba, 0x25, 0xa8, 0xe6, 0x6d, 0xf6, 0x72, 0x14, 0xc7, 0x55, 0x02, 0x93]
        );
        assert_eq!(
            key.tag(&msg),
            [0x3b, 0x62, 0xa9, 0xba, 0x62, 0x58, 0xf5, 0x61, 0x0f, 0x83, 0xe2, 0x64, 0xf3, 0x14, 0x97, 0xb4]
        );
        assert!(key.verify(&msg, &key.tag(&msg)));
        let mut bad = key.tag(&msg);
        bad[15] ^= 1;
        assert!(!key.verify(&msg, &bad) && !key.verify(&msg, &bad[..8]));
    }

    #[test]
    fn a_key_file_is_made_new_owner_only_and_read_back() {
        let dir = scratch("gen");
        let path = dir.join("link.key");
        let key = LinkKey::generate(&path).unwrap_or_else(|e| panic!("{e}"));
        let mode = std::fs::metadata(&path).map(|m| m.permissions().mode() & 0o777).unwrap_or(0);
        assert_eq!(mode, 0o600);
        assert_eq!(LinkKey::load(&path), Ok(key));
        assert_eq!(LinkKey::generate(&path), Err(KeyError::Exists { path: path.clone() }), "never overwritten");
        assert_eq!(format!("{key:?}"), "LinkKey(..)");
    }

    #[test]
    fn key_files_others_may_read_or_of_another_form_are_refused() {
        let dir = scratch("bad");
        let write = |name: &str, text: &[u8], mode: u32| {
            let p = dir.join(name);
            std::fs::write(&p, text).unwrap_or_else(|e| panic!("{e}"));
            std::fs::set_permissions(&p, std::fs::Permissions::from_mode(mode)).unwrap_or_else(|e| panic!("{e}"));
            p
        };
        let good = b"000102030405060708090a0b0c0d0e0f\n";
        let p = write("group", good, 0o640);
        assert_eq!(LinkKey::load(&p), Err(KeyError::Mode { path: p.clone(), mode: 0o640 }));
        let p = write("readonly", good, 0o400);
        assert!(LinkKey::load(&p).is_ok(), "0400 is owner-only too");
        for (name, text) in [
            ("short", &b"0001020304\n"[..]),
            ("twolines", b"000102030405060708090a0b0c0d0e0f\n\n"),
            ("nothex", b"zz0102030405060708090a0b0c0d0e0f"),
            ("long", &[b'a'; 4096][..]),
        ] {
            let p = write(name, text, 0o600);
            assert_eq!(LinkKey::load(&p), Err(KeyError::Format { path: p.clone() }), "{name}");
        }
        let p = write("zero", b"00000000000000000000000000000000", 0o600);
        assert_eq!(LinkKey::load(&p), Err(KeyError::Zero { path: p.clone() }));
        assert_eq!(LinkKey::load(&dir), Err(KeyError::NotAFile { path: dir.clone() }));
        assert!(matches!(LinkKey::load(&dir.join("none")), Err(KeyError::Read { .. })));
    }
}
