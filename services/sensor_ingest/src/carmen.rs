//! CARMEN laser logs (Radish / Freiburg format): `FLASER` scans and `ODOM` odometry, plain text or
//! gzip. Other messages (`PARAM` except the laser offset, `SYNC`, `NEFF`, `RLASER`, comments) are
//! skipped; malformed lines are counted and skipped; a read error (a truncated gzip) ends the read
//! but keeps every record read before it.
//!
//! Line formats (whitespace separated):
//! - `FLASER n r1 … rn x y theta odom_x odom_y odom_theta ipc_timestamp hostname logger_timestamp`
//!   with `n` ranges in metres over 180° starting at −90°; `x y theta` is the laser's pose.
//! - `ODOM x y theta tv rv accel ipc_timestamp hostname logger_timestamp`.
//!
//! Stamps are the `ipc_timestamp` in seconds.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

/// A laser scan line (`FLASER`).
#[derive(Debug, Clone, PartialEq)]
pub struct LaserRecord {
    pub stamp_s: f64,
    /// Ranges in metres; beam i points at `ANGLE_MIN_RAD + i · angle_increment_rad()`.
    pub ranges_m: Vec<f32>,
    /// Laser pose in the log's world frame.
    pub x_m: f64,
    pub y_m: f64,
    pub theta_rad: f64,
}

impl LaserRecord {
    /// Angle of the first beam in the laser frame.
    pub const ANGLE_MIN_RAD: f32 = -core::f32::consts::FRAC_PI_2;

    /// Angle between beams: the 180° field of view split into `n` beams (1° for 180 beams).
    pub fn angle_increment_rad(&self) -> f32 {
        core::f32::consts::PI / self.ranges_m.len().max(1) as f32
    }
}

/// An odometry line (`ODOM`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdomRecord {
    pub stamp_s: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub theta_rad: f64,
    /// Translational velocity.
    pub tv_mps: f64,
    /// Rotational velocity.
    pub rv_radps: f64,
}

/// One replayable record.
#[derive(Debug, Clone, PartialEq)]
pub enum Record {
    Laser(LaserRecord),
    Odom(OdomRecord),
}

impl Record {
    /// The record's stamp in seconds of the log.
    pub fn stamp_s(&self) -> f64 {
        match self {
            Record::Laser(l) => l.stamp_s,
            Record::Odom(o) => o.stamp_s,
        }
    }
}

/// Why one line could not be parsed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum LineError {
    /// Fewer fields than the message type needs.
    #[error("missing fields")]
    MissingFields,
    /// A numeric field is not a finite number.
    #[error("field {0} is not a finite number")]
    BadNumber(usize),
}

/// Why a log could not be read (completely).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CarmenError {
    /// The file could not be opened.
    #[error("{path}: cannot open: {source}")]
    Open {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// Reading stopped early (truncated or corrupt gzip, I/O error) after `line` lines.
    #[error("read error after line {line}: {source}")]
    Read {
        line: u64,
        #[source]
        source: std::io::Error,
    },
}

/// A parsed log.
#[derive(Debug, Default)]
pub struct CarmenLog {
    /// Records in file order (stamps of interleaved streams are not sorted in real logs).
    pub records: Vec<Record>,
    /// Lines of a known message type that failed to parse.
    pub malformed_lines: u64,
    /// Lines of other types, comments and blank lines.
    pub skipped_lines: u64,
    /// `PARAM robot_frontlaser_offset`: the laser's offset ahead of the base, if given.
    pub front_laser_offset_m: Option<f64>,
    /// Set when reading stopped early; `records` holds what was read before.
    pub error: Option<CarmenError>,
}

impl CarmenLog {
    /// Laser records.
    pub fn lasers(&self) -> impl Iterator<Item = &LaserRecord> {
        self.records.iter().filter_map(|r| match r {
            Record::Laser(l) => Some(l),
            Record::Odom(_) => None,
        })
    }

    /// Seconds between the first and the last record (stamps may be locally unordered).
    pub fn duration_s(&self) -> f64 {
        let (lo, hi) = self
            .records
            .iter()
            .map(Record::stamp_s)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| {
                (lo.min(t), hi.max(t))
            });
        if hi >= lo { hi - lo } else { 0.0 }
    }
}

/// What one line is.
#[derive(Debug, Clone, PartialEq)]
pub enum Line {
    Record(Record),
    FrontLaserOffset(f64),
    /// Another message type, a comment or a blank line.
    Skipped,
}

fn num(fields: &[&str], i: usize) -> Result<f64, LineError> {
    let s = fields.get(i).ok_or(LineError::MissingFields)?;
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(LineError::BadNumber(i)),
    }
}

/// Parses one line.
pub fn parse_line(line: &str) -> Result<Line, LineError> {
    let fields: Vec<&str> = line.split_ascii_whitespace().collect();
    match fields.first().copied() {
        Some("FLASER") => {
            let n_f = num(&fields, 1)?;
            if n_f < 0.0 || n_f.fract() != 0.0 || n_f > 100_000.0 {
                return Err(LineError::BadNumber(1));
            }
            let n = n_f as usize;
            // n ranges, laser pose (3), odom pose (3), ipc_timestamp; hostname and logger
            // timestamp are not needed.
            if fields.len() < 2 + n + 7 {
                return Err(LineError::MissingFields);
            }
            let mut ranges_m = Vec::with_capacity(n);
            for i in 2..2 + n {
                // Ranges are kept as f32: a finite f64 beyond f32::MAX would become infinite.
                let r = num(&fields, i)? as f32;
                if !r.is_finite() {
                    return Err(LineError::BadNumber(i));
                }
                ranges_m.push(r);
            }
            let p = 2 + n;
            Ok(Line::Record(Record::Laser(LaserRecord {
                x_m: num(&fields, p)?,
                y_m: num(&fields, p + 1)?,
                theta_rad: num(&fields, p + 2)?,
                stamp_s: num(&fields, p + 6)?,
                ranges_m,
            })))
        }
        Some("ODOM") => Ok(Line::Record(Record::Odom(OdomRecord {
            x_m: num(&fields, 1)?,
            y_m: num(&fields, 2)?,
            theta_rad: num(&fields, 3)?,
            tv_mps: num(&fields, 4)?,
            rv_radps: num(&fields, 5)?,
            stamp_s: num(&fields, 7)?,
        }))),
        Some("PARAM") if fields.get(1) == Some(&"robot_frontlaser_offset") => {
            Ok(Line::FrontLaserOffset(num(&fields, 2)?))
        }
        _ => Ok(Line::Skipped),
    }
}

/// Reads a whole log from `reader` (already decompressed).
pub fn read(reader: impl Read) -> CarmenLog {
    let mut log = CarmenLog::default();
    let mut r = BufReader::with_capacity(1 << 16, reader);
    let mut buf = Vec::with_capacity(4096);
    let mut line_no = 0u64;
    loop {
        buf.clear();
        match r.read_until(b'\n', &mut buf) {
            Ok(0) => break,
            Ok(_) => {}
            Err(source) => {
                // A partial last line is discarded with the error.
                log.error = Some(CarmenError::Read {
                    line: line_no,
                    source,
                });
                break;
            }
        }
        line_no += 1;
        let Ok(text) = std::str::from_utf8(&buf) else {
            log.malformed_lines += 1;
            continue;
        };
        match parse_line(text) {
            Ok(Line::Record(rec)) => log.records.push(rec),
            Ok(Line::FrontLaserOffset(m)) => log.front_laser_offset_m = Some(m),
            Ok(Line::Skipped) => log.skipped_lines += 1,
            Err(_) => log.malformed_lines += 1,
        }
    }
    log
}

/// Reads bytes that are either gzip (by magic number) or plain text.
pub fn read_bytes(bytes: &[u8]) -> CarmenLog {
    if bytes.starts_with(&[0x1f, 0x8b]) {
        read(flate2::read::MultiGzDecoder::new(bytes))
    } else {
        read(bytes)
    }
}

/// Opens and reads a log file (`*.log.gz` or plain); only failing to open it is an `Err`.
pub fn open(path: &Path) -> Result<CarmenLog, CarmenError> {
    let bytes = std::fs::read(path).map_err(|source| CarmenError::Open {
        path: path.to_owned(),
        source,
    })?;
    Ok(read_bytes(&bytes))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn flaser(n: usize, r: f32, x: f64, t: f64) -> String {
        let ranges: Vec<String> = (0..n).map(|_| r.to_string()).collect();
        format!(
            "FLASER {n} {} {x} 0 0.5 {x} 0 0.5 {t} pippo {t}\n",
            ranges.join(" ")
        )
    }

    fn small_log() -> String {
        let mut s = String::from("# message formats defined: PARAM SYNC ODOM FLASER\n");
        s += "PARAM robot_frontlaser_offset 0.12 nohost 0\n";
        s += "ODOM 0 0 0 0 0 0 0.5 pippo 0.5\n";
        s += &flaser(180, 1.5, 0.0, 0.6);
        s += "NEFF 15\n";
        s += "SYNC 1 2 3\n";
        s += "ODOM 1 2 0.25 0.3 0.1 0 0.7 pippo 0.7\n";
        s += "ODOM 1 two 0.25 0.3 0.1 0 0.8 pippo 0.8\n";
        s += "FLASER 180 1 2 3\n";
        s += &flaser(3, 2.0, 1.0, 0.9);
        s
    }

    #[test]
    fn a_small_log_yields_its_scans_and_odometry_and_counts_malformed_lines() {
        let log = read(small_log().as_bytes());
        assert!(log.error.is_none());
        assert_eq!(log.records.len(), 4);
        assert_eq!(log.malformed_lines, 2);
        assert_eq!(log.skipped_lines, 3, "comment, NEFF and SYNC");
        assert_eq!(log.front_laser_offset_m, Some(0.12));
        match &log.records[1] {
            Record::Laser(l) => {
                assert_eq!(l.ranges_m.len(), 180);
                assert_eq!(l.stamp_s, 0.6);
                assert_eq!(l.theta_rad, 0.5);
                assert!((l.angle_increment_rad() - 1f32.to_radians()).abs() < 1e-7);
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(
            log.records[2],
            Record::Odom(OdomRecord {
                stamp_s: 0.7,
                x_m: 1.0,
                y_m: 2.0,
                theta_rad: 0.25,
                tv_mps: 0.3,
                rv_radps: 0.1
            })
        );
        assert!((log.duration_s() - 0.4).abs() < 1e-12);
    }

    #[test]
    fn non_finite_numbers_and_missing_fields_are_line_errors() {
        assert_eq!(
            parse_line("ODOM 0 0 nan 0 0 0 1 h 1"),
            Err(LineError::BadNumber(3))
        );
        assert_eq!(parse_line("ODOM 0 0"), Err(LineError::MissingFields));
        assert_eq!(parse_line("FLASER -3 1"), Err(LineError::BadNumber(1)));
        assert_eq!(parse_line(""), Ok(Line::Skipped));
    }

    fn gzip(text: &str) -> Vec<u8> {
        let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
        e.write_all(text.as_bytes()).unwrap();
        e.finish().unwrap()
    }

    #[test]
    fn gzip_logs_are_read_like_plain_ones() {
        let log = read_bytes(&gzip(&small_log()));
        assert!(log.error.is_none());
        assert_eq!(log.records.len(), 4);
    }

    #[test]
    fn a_truncated_gzip_reports_an_error_and_keeps_what_was_read() {
        let mut text = String::new();
        for i in 0..200 {
            text += &format!("ODOM {i} 0 0 0 0 0 {i}.5 pippo {i}.5\n");
        }
        let gz = gzip(&text);
        let log = read_bytes(&gz[..gz.len() * 2 / 3]);
        assert!(
            matches!(log.error, Some(CarmenError::Read { .. })),
            "{:?}",
            log.error
        );
        assert!(!log.records.is_empty() && log.records.len() < 200);
        // What was kept is a clean prefix.
        for (i, r) in log.records.iter().enumerate() {
            assert_eq!(r.stamp_s(), i as f64 + 0.5);
        }
    }

    #[test]
    fn the_intel_lab_log_has_scans_of_180_finite_beams() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/carmen");
        let path = Path::new(dir).join("intel-corrected.log.gz");
        if !path.exists() {
            eprintln!("skipping: {} not present", path.display());
            return;
        }
        let log = open(&path).unwrap();
        assert!(log.error.is_none(), "{:?}", log.error);
        let scans: Vec<&LaserRecord> = log.lasers().collect();
        assert!(!scans.is_empty());
        for s in &scans {
            assert_eq!(s.ranges_m.len(), 180);
            assert!(s.ranges_m.iter().all(|r| r.is_finite()));
        }
        assert!(log.records.len() > scans.len(), "ODOM lines too");
        assert_eq!(log.malformed_lines, 0);
        assert!(log.duration_s() > 60.0, "{}", log.duration_s());
    }
}
