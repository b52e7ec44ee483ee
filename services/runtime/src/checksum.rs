//! A cheap payload checksum for integrity checks of large buffers (fixtures, benchmarks): the
//! wrapping sum of the payload's little-endian 64-bit words plus its tail bytes. Reads every byte
//! at memory speed (the loop vectorises), so verifying an 8 MiB frame costs well under a millisecond.
//! Also FNV-1a 64, a stable hash of short keys (query fingerprints, topic names).

/// Checksum of `bytes`.
pub fn sum64(bytes: &[u8]) -> u64 {
    let words = bytes.chunks_exact(8);
    let tail = words.remainder();
    let body = words
        .map(|w| u64::from_le_bytes(w.try_into().expect("chunks of 8")))
        .fold(0u64, u64::wrapping_add);
    tail.iter().fold(body, |acc, &b| acc.wrapping_add(b as u64))
}

/// Checksum of `len` bytes that all equal `byte`, without touching memory.
pub fn uniform_sum64(len: usize, byte: u8) -> u64 {
    let word = u64::from_le_bytes([byte; 8]);
    ((len / 8) as u64)
        .wrapping_mul(word)
        .wrapping_add((len % 8) as u64 * byte as u64)
}

/// FNV-1a, 64-bit: stable across builds and platforms (unlike `std`'s hasher), for short keys.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fnv1a(pub u64);

impl Default for Fnv1a {
    fn default() -> Self {
        Fnv1a(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv1a {
    /// Hashes `b` into the state.
    pub fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= x as u64;
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }

    /// Hashes `v` as its little-endian bytes.
    pub fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_uniform_buffer_sums_as_predicted_at_every_length() {
        for len in [0, 1, 7, 8, 9, 4096, 921_601] {
            assert_eq!(
                sum64(&vec![0xab; len]),
                uniform_sum64(len, 0xab),
                "len {len}"
            );
        }
    }

    #[test]
    fn one_flipped_bit_changes_the_sum() {
        let mut v = vec![7u8; 1000];
        let good = sum64(&v);
        v[500] ^= 0x10;
        assert_ne!(sum64(&v), good);
    }
}
