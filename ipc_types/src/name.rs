//! Fixed-capacity names that can live in shared memory.

use core::fmt;

use iceoryx2::prelude::ZeroCopySend;

/// Capacity of a [`Name`] in bytes.
pub const NAME_CAPACITY: usize = 32;
/// Capacity of a [`Text`] in bytes.
pub const TEXT_CAPACITY: usize = 256;

/// Defines a fixed-capacity, zero-padded UTF-8 string type.
macro_rules! fixed_str {
    ($(#[$doc:meta])* $ty:ident, $cap:expr, $type_name:literal) => {
        $(#[$doc])*
        #[derive(Clone, Copy, PartialEq, Eq, Hash, ZeroCopySend)]
        #[repr(C)]
        #[type_name($type_name)]
        pub struct $ty {
            bytes: [u8; $cap],
        }

        impl Default for $ty {
            fn default() -> Self {
                Self { bytes: [0; $cap] }
            }
        }

        impl $ty {
            /// Capacity in bytes.
            pub const CAPACITY: usize = $cap;

            /// Builds the string, truncating at a character boundary past the capacity.
            pub fn new(s: &str) -> Self {
                let mut end = s.len().min($cap);
                while !s.is_char_boundary(end) {
                    end -= 1;
                }
                let mut bytes = [0; $cap];
                bytes[..end].copy_from_slice(&s.as_bytes()[..end]);
                Self { bytes }
            }

            /// The string up to its first zero byte; corrupt (non UTF-8) bytes read as `"<invalid>"`.
            pub fn as_str(&self) -> &str {
                let len = self.bytes.iter().position(|&b| b == 0).unwrap_or($cap);
                core::str::from_utf8(&self.bytes[..len]).unwrap_or("<invalid>")
            }
        }

        impl fmt::Debug for $ty {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                write!(f, "{:?}", self.as_str())
            }
        }

        impl fmt::Display for $ty {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.as_str())
            }
        }
    };
}

fixed_str!(
    /// A UTF-8 name of at most 32 bytes, zero-padded (frame ids, robot ids, service names).
    Name,
    NAME_CAPACITY,
    "seeker.Name.v1"
);

fixed_str!(
    /// A UTF-8 text of at most 256 bytes, zero-padded (task instructions, short VLM reasons).
    Text,
    TEXT_CAPACITY,
    "seeker.Text.v1"
);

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
    fn a_text_holds_a_sentence() {
        let t = Text::new("find the cup on the table");
        assert_eq!(t.as_str(), "find the cup on the table");
        assert_eq!(Text::new(&"x".repeat(300)).as_str().len(), TEXT_CAPACITY);
    }

    #[test]
    fn a_corrupt_name_reads_as_invalid() {
        let mut n = Name::new("x");
        n.bytes[0] = 0xff;
        assert_eq!(n.as_str(), "<invalid>");
    }
}
