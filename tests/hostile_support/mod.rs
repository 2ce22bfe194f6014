//! Helpers of the hostile-input tests (`bad_input.rs`, `fuzz_decoder.rs`): rewriting the size a
//! PNG or JPEG header claims.
#![allow(dead_code)]

/// Rewrites the size a PNG's IHDR or a JPEG's SOF declares (PNG: with its CRC fixed).
pub fn claim_size(b: &mut [u8], w: u32, h: u32) {
    if b.starts_with(b"\x89PNG") && b.len() >= 33 {
        b[16..20].copy_from_slice(&w.to_be_bytes());
        b[20..24].copy_from_slice(&h.to_be_bytes());
        let crc = crc32(&b[12..29]);
        b[29..33].copy_from_slice(&crc.to_be_bytes());
        return;
    }
    let mut i = 2;
    while i + 9 < b.len() && b[i] == 0xFF {
        if matches!(b[i + 1], 0xC0..=0xC2) {
            b[i + 5..i + 7].copy_from_slice(&(h.min(65535) as u16).to_be_bytes());
            b[i + 7..i + 9].copy_from_slice(&(w.min(65535) as u16).to_be_bytes());
            return;
        }
        i += 2 + u16::from_be_bytes([b[i + 2], b[i + 3]]) as usize;
    }
}

pub fn crc32(data: &[u8]) -> u32 {
    let mut c = !0u32;
    for &x in data {
        c ^= x as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
    }
    !c
}
