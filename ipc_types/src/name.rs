//! Fixed-capacity names that can live in shared memory.

use core::fmt;

use iceoryx2::prelude::ZeroCopySend;

/// Capacity of a [`Name`] in bytes.
pub const NAME_CAPACITY: usize = 32;

/// A UTF-8 name of at most 32 bytes, zero-padded (frame ids, robot ids, service names).
#[derive(Clone, Copy, PartialEq, Eq, Hash, ZeroCopySend)]
#[repr(C)]
#[type_name("seeker.Name.v1")]
pub struct Name {
    bytes: [u8; NAME_CAPACITY],
}

impl Default for Name {
    fn default() -> Self {
        Self {
            bytes: [0; NAME_CAPACITY],
        }
    }
}

impl Name {
    /// Builds a name, truncating at a character boundary past 32 bytes.
    pub fn new(s: &str) -> Self {
        let mut end = s.len().min(NAME_CAPACITY);
        while !s.is_char_boundary(end) {
            end -= 1;
        }
        let mut bytes = [0; NAME_CAPACITY];
        bytes[..end].copy_from_slice(&s.as_bytes()[..end]);
        Self { bytes }
    }

    /// The name up to its first zero byte; a corrupt (non UTF-8) name reads as `"<invalid>"`.
    pub fn as_str(&self) -> &str {
        let len = self
            .bytes
            .iter()
            .position(|&b| b == 0)
            .unwrap_or(NAME_CAPACITY);
        core::str::from_utf8(&self.bytes[..len]).unwrap_or("<invalid>")
    }
}

impl fmt::Debug for Name {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{:?}", self.as_str())
    }
}

impl fmt::Display for Name {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_name_round_trips_and_truncates_on_a_char_boundary() {
        assert_eq!(Name::new("bev_mapper").as_str(), "bev_mapper");
        let long = "é".repeat(20); // 40 bytes
        let n = Name::new(&long);
        assert_eq!(n.as_str(), "é".repeat(16));
    }

    #[test]
    fn a_corrupt_name_reads_as_invalid() {
        let mut n = Name::new("x");
        n.bytes[0] = 0xff;
        assert_eq!(n.as_str(), "<invalid>");
    }
}
