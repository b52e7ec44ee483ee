//! Replaying a CARMEN log on a clock: which records are due after `elapsed` at `speed` × real
//! time, and the messages they become. Pure; the adapter feeds it the elapsed wall time.
//!
//! Output stamps are the log's own time (`ipc_timestamp` in ns), and the replay's "run clock" for
//! the future-stamp check is the newest stamp replayed so far: a record is only replayed once the
//! replay clock has reached it, so replayed data is never in the future. Records are replayed in
//! file order; real logs interleave streams with locally unsorted stamps, and those go through
//! the same per-stream order check as live data.

use std::time::Duration;

use ipc_types::{LaserScan, MsgHeader, Name, Odometry, Twist2};

use crate::carmen::{CarmenLog, LaserRecord, OdomRecord, Record};
use crate::frames::{planar, to_pose3};

/// A log being replayed.
#[derive(Debug)]
pub struct Replay {
    log: CarmenLog,
    next: usize,
    t0_s: f64,
    clock_ns: u64,
}

impl Replay {
    /// Starts at the log's first record.
    pub fn new(log: CarmenLog) -> Self {
        let t0_s = log.records.first().map(Record::stamp_s).unwrap_or(0.0);
        Self {
            log,
            next: 0,
            t0_s,
            clock_ns: 0,
        }
    }

    /// The log.
    pub fn log(&self) -> &CarmenLog {
        &self.log
    }

    /// True once every record was handed out.
    pub fn done(&self) -> bool {
        self.next >= self.log.records.len()
    }

    /// Records handed out so far.
    pub fn position(&self) -> usize {
        self.next
    }

    /// The replay clock: the newest stamp handed out, in ns of the log.
    pub fn clock_ns(&self) -> u64 {
        self.clock_ns
    }

    /// The next record in file order if it is due `elapsed` into the replay at `speed` × real
    /// time (`speed` 0: every record is due at once), with the replay clock after it.
    pub fn next_due(&mut self, elapsed: Duration, speed: f64) -> Option<(&Record, u64)> {
        let rec = self.log.records.get(self.next)?;
        if speed > 0.0 {
            let due_s = (rec.stamp_s() - self.t0_s) / speed;
            if due_s > elapsed.as_secs_f64() {
                return None;
            }
        }
        self.next += 1;
        self.clock_ns = self.clock_ns.max(stamp_ns(rec.stamp_s()));
        Some((rec, self.clock_ns))
    }
}

/// Log seconds as nanoseconds (negative stamps clamp to 0).
pub fn stamp_ns(stamp_s: f64) -> u64 {
    (stamp_s.max(0.0) * 1e9).round() as u64
}

/// The raw scan header of a laser record (its ranges are the payload); the pose is left for
/// ingest to fill from the odometry history.
pub fn scan_header(rec: &LaserRecord, range_max_m: f32) -> LaserScan {
    LaserScan {
        header: MsgHeader {
            stamp_ns: stamp_ns(rec.stamp_s),
            frame_id: Name::new("lidar"),
            ..MsgHeader::default()
        },
        angle_min_rad: LaserRecord::ANGLE_MIN_RAD,
        angle_increment_rad: rec.angle_increment_rad(),
        range_min_m: 0.0,
        range_max_m,
        count: rec.ranges_m.len() as u32,
        ..LaserScan::default()
    }
}

/// The raw odometry message of an odometry record.
pub fn odometry(rec: &OdomRecord) -> Odometry {
    Odometry {
        header: MsgHeader {
            stamp_ns: stamp_ns(rec.stamp_s),
            frame_id: Name::new("world"),
            ..MsgHeader::default()
        },
        pose_world_base: to_pose3(&planar(rec.x_m, rec.y_m, rec.theta_rad)),
        twist_base: Twist2 {
            vx_mps: rec.tv_mps,
            vy_mps: 0.0,
            wz_radps: rec.rv_radps,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::carmen;

    fn log() -> CarmenLog {
        carmen::read(
            "ODOM 0 0 0 0 0 0 10.0 h 10.0\nODOM 1 0 0 0 0 0 11.0 h 11.0\nODOM 2 0 0 0 0 0 12.0 h 12.0\n"
                .as_bytes(),
        )
    }

    #[test]
    fn records_are_due_at_their_log_time_divided_by_the_speed() {
        let mut r = Replay::new(log());
        let secs = Duration::from_secs_f64;
        assert!(
            r.next_due(secs(0.0), 2.0).is_some(),
            "the first is due at once"
        );
        assert!(r.next_due(secs(0.49), 2.0).is_none());
        assert!(r.next_due(secs(0.5), 2.0).is_some());
        assert_eq!(r.clock_ns(), 11_000_000_000);
        assert!(!r.done());
        assert!(r.next_due(secs(1.0), 2.0).is_some());
        assert!(r.done());
        assert!(r.next_due(secs(100.0), 2.0).is_none());
    }

    #[test]
    fn at_speed_zero_every_record_is_due_at_once() {
        let mut r = Replay::new(log());
        let mut n = 0;
        while r.next_due(Duration::ZERO, 0.0).is_some() {
            n += 1;
        }
        assert_eq!(n, 3);
    }

    #[test]
    fn records_become_messages_stamped_in_log_time() {
        let rec = OdomRecord {
            stamp_s: 1.5,
            x_m: 1.0,
            y_m: 2.0,
            theta_rad: 0.5,
            tv_mps: 0.2,
            rv_radps: 0.1,
        };
        let o = odometry(&rec);
        assert_eq!(o.header.stamp_ns, 1_500_000_000);
        assert_eq!((o.pose_world_base.x_m, o.pose_world_base.y_m), (1.0, 2.0));
        assert_eq!(o.twist_base.vx_mps, 0.2);
        let laser = LaserRecord {
            stamp_s: 2.0,
            ranges_m: vec![1.0; 180],
            x_m: 0.0,
            y_m: 0.0,
            theta_rad: 0.0,
        };
        let s = scan_header(&laser, 81.0);
        assert_eq!((s.count, s.range_max_m), (180, 81.0));
        assert_eq!(s.header.stamp_ns, 2_000_000_000);
    }

    #[test]
    fn the_intel_lab_log_replays_with_scans_posed_where_the_log_put_its_laser() {
        use crate::frames::{from_pose3, yaw_rad};
        use crate::{Config, Ingest, Stream};
        use core::mem::MaybeUninit;

        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/carmen");
        let path = std::path::Path::new(dir).join("intel-corrected.log.gz");
        if !path.exists() {
            eprintln!("skipping: {} not present", path.display());
            return;
        }
        let log = carmen::open(&path).unwrap();
        let robot = seeker_runtime::robot::resolve("wheeled").unwrap();
        let cfg = Config::default();
        let mut ing = Ingest::new(cfg.clone(), &robot)
            .with_log_lidar(log.front_laser_offset_m.unwrap_or(0.0));
        let scans = log.lasers().count();
        let mut r = Replay::new(log);
        let mut errors_m = Vec::new();
        let mut dst = Vec::new();
        while let Some((rec, now_ns)) = r.next_due(Duration::ZERO, 0.0) {
            match rec {
                Record::Laser(l) => {
                    let Ok(out) = ing.admit_scan(now_ns, &scan_header(l, cfg.carmen_range_max_m))
                    else {
                        continue;
                    };
                    dst.resize(l.ranges_m.len(), MaybeUninit::uninit());
                    if ing.fill_scan(&out, &l.ranges_m, &mut dst).is_ok() {
                        let p = from_pose3(&out.pose_world_sensor).unwrap();
                        let dx = p.translation.x - l.x_m;
                        let dy = p.translation.y - l.y_m;
                        let dyaw = (yaw_rad(&p) - l.theta_rad).sin().abs();
                        errors_m.push((dx.hypot(dy), dyaw));
                    }
                }
                Record::Odom(o) => {
                    let _ = ing.odom(now_ns, &odometry(o));
                }
            }
        }
        let accepted = ing.accepted(Stream::Scan) as usize;
        assert!(
            accepted * 10 >= scans * 9,
            "{accepted} of {scans} scans posed"
        );
        errors_m.sort_by(|a, b| a.0.total_cmp(&b.0));
        let median = errors_m[errors_m.len() / 2];
        // The log's ODOM lines are close to, not equal to, its corrected FLASER poses (and arrive
        // out of order): interpolated odometry lands ~5 cm / ~3° from the laser pose at the median.
        assert!(median.0 < 0.1 && median.1 < 0.1, "median error {median:?}");
    }
}
