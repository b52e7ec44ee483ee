//! Every MCAP file in the shared test data (from the mcap crate and rosbag2) is read in full or
//! refused with a clear error; none makes the reader panic.

use std::path::{Path, PathBuf};

use seeker_recorder::read;

const SHARED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/mcap");

/// The malformed files of the set: a chunk whose records run past its end, and a zstd chunk with
/// padding around its frame whose records then do not parse (a message on an undefined channel).
const MALFORMED: &[&str] = &["chunk_not_closed.mcap", "zstd_chunk_with_padding.mcap"];

fn mcap_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.filter_map(Result::ok) {
        let p = e.path();
        if p.is_dir() {
            mcap_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "mcap") {
            out.push(p);
        }
    }
}

#[test]
fn every_shared_mcap_file_is_read_or_refused_with_a_clear_error() {
    let dir = Path::new(SHARED);
    if !dir.is_dir() {
        eprintln!("skipped: no shared MCAP data at {SHARED}");
        return;
    }
    let mut files = Vec::new();
    mcap_files(dir, &mut files);
    files.sort();
    assert!(!files.is_empty(), "no .mcap files under {SHARED}");
    let (mut read_ok, mut refused) = (0, 0);
    for f in &files {
        let name = f.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        let expect_refusal = MALFORMED.contains(&name);
        let result = read::validate(f);
        assert_eq!(
            result.is_err(),
            expect_refusal,
            "{}: {:?}",
            f.display(),
            result.as_ref().err()
        );
        match result {
            Ok(info) => {
                read_ok += 1;
                eprintln!("read    {}: {} messages", f.display(), info.messages);
                // info (the summary path) agrees with the full read.
                let quick = read::info(f).expect("a valid file has info");
                assert_eq!(quick.messages, info.messages, "{}", f.display());
            }
            Err(e) => {
                refused += 1;
                let msg = e.to_string();
                eprintln!("refused {msg}");
                assert!(
                    msg.contains(&*f.to_string_lossy()),
                    "the error names the file: {msg}"
                );
                assert!(
                    !matches!(e, read::ReadError::ReaderPanicked { .. }),
                    "the reader panicked on {}: {msg}",
                    f.display()
                );
            }
        }
    }
    eprintln!("{read_ok} read, {refused} refused");
    assert!(read_ok > 0);
}
