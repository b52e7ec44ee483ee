//! What seeker's fuzz tests (`tests/fuzz_*.rs` of each crate) share: the proptest settings, a
//! byte-level mutation of a valid input (the inputs a parser really meets are nearly valid:
//! truncated files, flipped bits, a stray character), and a scratch directory that goes away
//! even when the test fails. A dev-dependency only.

pub mod cdr;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use proptest::prelude::*;
use proptest::sample::Index;

/// Proptest's default case count (256; `PROPTEST_CASES` raises it for a longer hunt) and no
/// failure files: a failure found becomes a plain regression test beside the property instead.
pub fn config() -> ProptestConfig {
    ProptestConfig {
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

/// [`config`] with `cases` cases (unless `PROPTEST_CASES` says otherwise), for properties whose
/// case is expensive (files, processes).
pub fn config_with_cases(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases: std::env::var("PROPTEST_CASES")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(cases),
        ..config()
    }
}

/// One byte-level edit of an input.
#[derive(Debug, Clone)]
pub enum ByteEdit {
    /// Flip bit `b` of one byte.
    Flip(Index, u8),
    /// Overwrite one byte.
    Set(Index, u8),
    /// Insert a byte.
    Insert(Index, u8),
    /// Remove one byte.
    Remove(Index),
    /// Cut the input there (a crash mid-write, a partial download).
    Truncate(Index),
}

/// 1 to `max_edits - 1` edits; inserted bytes come from `alphabet` (the characters that matter to
/// the parser, more often than chance would pick them), or any byte when it is empty.
pub fn byte_edits(
    alphabet: &'static [u8],
    max_edits: usize,
) -> impl Strategy<Value = Vec<ByteEdit>> {
    let insert = if alphabet.is_empty() {
        any::<u8>().boxed()
    } else {
        prop::sample::select(alphabet.to_vec()).boxed()
    };
    let edit = prop_oneof![
        2 => (any::<Index>(), 0u8..8).prop_map(|(i, b)| ByteEdit::Flip(i, b)),
        1 => (any::<Index>(), any::<u8>()).prop_map(|(i, v)| ByteEdit::Set(i, v)),
        1 => (any::<Index>(), insert).prop_map(|(i, v)| ByteEdit::Insert(i, v)),
        1 => any::<Index>().prop_map(ByteEdit::Remove),
        1 => any::<Index>().prop_map(ByteEdit::Truncate),
    ];
    prop::collection::vec(edit, 1..max_edits.max(2))
}

/// `bytes` with `edits` applied in order.
pub fn apply(mut bytes: Vec<u8>, edits: &[ByteEdit]) -> Vec<u8> {
    for e in edits {
        let n = bytes.len();
        match e {
            ByteEdit::Insert(i, v) => bytes.insert(i.index(n + 1), *v),
            _ if n == 0 => {}
            ByteEdit::Flip(i, b) => bytes[i.index(n)] ^= 1 << (b % 8),
            ByteEdit::Set(i, v) => bytes[i.index(n)] = *v,
            ByteEdit::Remove(i) => {
                bytes.remove(i.index(n));
            }
            ByteEdit::Truncate(i) => bytes.truncate(i.index(n)),
        }
    }
    bytes
}

/// One edit of a valid TOML file: a byte edit, or a hostile value for one `key = value` line
/// (valid TOML, wrong for the key: `nan`, `-1`, `[]`, …), so the typed loader's checks are reached
/// instead of only its syntax errors.
#[derive(Debug, Clone)]
pub enum TomlEdit {
    Byte(ByteEdit),
    /// Replaces the value of the n-th `key = value` line.
    Value(Index, &'static str),
}

/// 1 to `max_edits - 1` edits of a TOML file, byte edits and `hostile` values about equally often.
pub fn toml_edits(
    hostile: &'static [&'static str],
    max_edits: usize,
) -> impl Strategy<Value = Vec<TomlEdit>> {
    let edit = prop_oneof![
        byte_edits(b"[]{}=\".,#\n 0123456789", 2).prop_map(|mut e| TomlEdit::Byte(e.remove(0))),
        (any::<Index>(), prop::sample::select(hostile)).prop_map(|(i, v)| TomlEdit::Value(i, v)),
    ];
    prop::collection::vec(edit, 1..max_edits.max(2))
}

/// `text` with its `which`-th `key = value` line's value replaced by `value` (comments are not
/// assignments; unchanged when it has none).
pub fn with_value(text: &str, which: &Index, value: &str) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let assignments: Vec<usize> = (0..lines.len())
        .filter(|&k| !lines[k].trim_start().starts_with('#') && lines[k].contains(" = "))
        .collect();
    if !assignments.is_empty() {
        let k = assignments[which.index(assignments.len())];
        let key = lines[k].split(" = ").next().unwrap_or("").to_owned();
        lines[k] = format!("{key} = {value}");
    }
    lines.join("\n")
}

/// `text` with `edits` applied in order (bytes that stop being UTF-8 are replaced).
pub fn apply_toml(text: &str, edits: &[TomlEdit]) -> String {
    let mut text = text.to_owned();
    for e in edits {
        text = match e {
            TomlEdit::Byte(b) => {
                String::from_utf8_lossy(&apply(text.into_bytes(), std::slice::from_ref(b)))
                    .into_owned()
            }
            TomlEdit::Value(i, v) => with_value(&text, i, v),
        };
    }
    text
}

/// A fresh directory under the system temp dir, removed on drop (also when the test panics).
#[derive(Debug)]
pub struct Scratch(PathBuf);

impl Scratch {
    /// `<tmp>/seeker-<tag>-<pid>-<n>`, created empty.
    pub fn new(tag: &str) -> Self {
        static N: AtomicU64 = AtomicU64::new(0);
        let n = N.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("seeker-{tag}-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create a scratch directory");
        Self(dir)
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.0
    }

    /// Writes `bytes` to `name` inside the directory; returns its path.
    pub fn write(&self, name: &str, bytes: &[u8]) -> PathBuf {
        let p = self.0.join(name);
        std::fs::write(&p, bytes).expect("write a scratch file");
        p
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;

    #[test]
    fn edits_keep_indices_in_range_and_a_truncation_shortens() {
        let mut runner = TestRunner::deterministic();
        for _ in 0..500 {
            let edits = byte_edits(b"xyz", 6)
                .new_tree(&mut runner)
                .unwrap()
                .current();
            let out = apply(b"hello world".to_vec(), &edits);
            assert!(out.len() <= 11 + edits.len());
        }
        let edits = byte_edits(b"", 4).new_tree(&mut runner).unwrap().current();
        assert!(apply(Vec::new(), &edits).len() <= edits.len());
    }

    #[test]
    fn a_scratch_directory_goes_away_on_drop() {
        let s = Scratch::new("testkit");
        let p = s.write("a.txt", b"1");
        assert!(p.exists());
        let dir = s.path().to_owned();
        drop(s);
        assert!(!dir.exists());
    }
}
