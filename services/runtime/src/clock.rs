//! The run clock services read instead of the system clock: wall time on a robot, the simulator's
//! `sys/clock` in simulation, so runs can go faster than real time and replays repeat exactly.

use std::time::{SystemTime, UNIX_EPOCH};

/// A source of the run's time in nanoseconds.
#[derive(Debug, Clone)]
pub enum Clock {
    /// Nanoseconds since the Unix epoch from the system clock.
    Wall,
    /// The latest `sys/clock` tick; stands still between ticks, 0 before the first.
    Sim { latest_ns: u64 },
}

impl Clock {
    /// Now, in nanoseconds of the run clock.
    pub fn now_ns(&self) -> u64 {
        match self {
            Clock::Wall => wall_now_ns(),
            Clock::Sim { latest_ns } => *latest_ns,
        }
    }

    /// True when time comes from the simulator.
    pub fn is_sim(&self) -> bool {
        matches!(self, Clock::Sim { .. })
    }

    /// Advances a simulated clock; time never goes backwards (a stale tick is ignored).
    pub fn observe_tick(&mut self, sim_time_ns: u64) {
        if let Clock::Sim { latest_ns } = self {
            *latest_ns = (*latest_ns).max(sim_time_ns);
        }
    }
}

/// Wall time in nanoseconds since the Unix epoch.
pub fn wall_now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// `CLOCK_MONOTONIC` in nanoseconds: shared by every process on the machine, never jumps; for
/// one-way latency measurements between processes.
pub fn mono_now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sim_clock_follows_ticks_and_never_goes_back() {
        let mut c = Clock::Sim { latest_ns: 0 };
        assert_eq!(c.now_ns(), 0);
        c.observe_tick(5_000);
        c.observe_tick(3_000);
        assert_eq!(c.now_ns(), 5_000);
        assert!(c.is_sim());
    }

    #[test]
    fn the_wall_clock_ignores_ticks() {
        let mut c = Clock::Wall;
        let before = c.now_ns();
        c.observe_tick(1);
        assert!(c.now_ns() >= before);
    }
}
