//! An independent reading of the driver protocol's frame layout (`crates/io/PROTOCOL.md`, v3)
//! for the fuzz tests' oracles: written from the document's tables, not from the decoder.

/// Channel bits of the protocol: the base and 14 arm joints.
const CHANNEL_BITS: u32 = 15;

/// CRC-32/ISO-HDLC, bit by bit, as zlib's `crc32`.
pub fn crc32(bytes: &[u8]) -> u32 {
    let mut c = !0u32;
    for &b in bytes {
        c ^= u32::from(b);
        for _ in 0..8 {
            c = if c & 1 != 0 { (c >> 1) ^ 0xEDB8_8320 } else { c >> 1 };
        }
    }
    !c
}

/// Write a valid CRC over whatever the body of `b` is (a datagram shorter than a CRC is left).
pub fn seal(b: &mut [u8]) {
    if let Some(body) = b.len().checked_sub(4) {
        let crc = crc32(&b[..body]);
        b[body..].copy_from_slice(&crc.to_le_bytes());
    }
}

/// The little-endian u16 at `at`.
pub fn u16_at(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}

/// The little-endian u32 at `at`.
pub fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

/// The little-endian u64 at `at`.
pub fn u64_at(b: &[u8], at: usize) -> u64 {
    let mut x = [0u8; 8];
    x.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(x)
}

/// Bytes of the header, of a tag, of the CRC.
const HEADER: usize = 40;
const TAG: usize = 16;
const CRC: usize = 4;

/// Whether `b` carries a tag (flags bit 0).
pub fn tagged(b: &[u8]) -> bool {
    b.get(9).is_some_and(|f| f & 1 == 1)
}

/// Where the header and payload end (what the tag covers) in a frame of `b.len()` bytes.
fn body_end(b: &[u8]) -> usize {
    b.len().saturating_sub(CRC + if tagged(b) { TAG } else { 0 })
}

/// Whether `b` is an intact frame of `kind` (1 sensors, 2 command): at most 1024 bytes, magic,
/// version 3, the kind, flags 0 or 1, a non-empty mask of known channels, the payload length of
/// that mask (field and datagram, with the tag when flagged), the CRC.
pub fn intact(b: &[u8], kind: u8) -> bool {
    if b.len() < HEADER + CRC || b.len() > 1024 || &b[..4] != b"BBOT" || b[4] != 3 || b[5] != kind || b[9] > 1 {
        return false;
    }
    let mask = u32_at(b, 12);
    if mask == 0 || mask >> CHANNEL_BITS != 0 {
        return false;
    }
    let (base, joints) = (mask & 1 == 1, (mask >> 1).count_ones() as usize);
    let payload =
        if kind == 1 { 8 + if base { 72 } else { 0 } + 24 * joints } else { (if base { 32 } else { 0 }) + 8 * joints };
    usize::from(u16_at(b, 6)) == payload
        && b.len() == HEADER + payload + if tagged(b) { TAG } else { 0 } + CRC
        && u32_at(b, b.len() - CRC) == crc32(&b[..b.len() - CRC])
}

/// SipHash-2-4 with a 128-bit tag of `bytes` under `key` (the reference's `siphash` with
/// outlen 16).
pub fn tag(key: &[u8; 16], bytes: &[u8]) -> [u8; 16] {
    siphasher::sip128::SipHasher24::new_with_key(key).hash(bytes).as_bytes()
}

/// Whether the intact frame `b` is authentic under `key` (a link with a key: tagged, with the
/// tag of its header and payload) or, without a key, untagged.
pub fn authentic(b: &[u8], key: Option<&[u8; 16]>) -> bool {
    match key {
        None => !tagged(b),
        Some(k) => tagged(b) && b.get(body_end(b)..b.len() - CRC) == Some(&tag(k, &b[..body_end(b)])[..]),
    }
}

/// Write a valid tag under `key` (when `b` is flagged tagged and long enough) and then a valid
/// CRC over whatever the body of `b` is: a forger who holds the key.
pub fn sign(b: &mut [u8], key: &[u8; 16]) {
    let end = body_end(b);
    if tagged(b) && b.len() >= end + TAG + CRC {
        let t = tag(key, &b[..end]);
        b[end..end + TAG].copy_from_slice(&t);
    }
    seal(b);
}
