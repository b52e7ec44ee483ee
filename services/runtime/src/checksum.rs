//! A cheap payload checksum for integrity checks of large buffers (fixtures, benchmarks): the
//! wrapping sum of the payload's little-endian 64-bit words plus its tail bytes. Reads every byte
//! at memory speed (the loop vectorises), so verifying an 8 MiB frame costs well under a millisecond.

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
