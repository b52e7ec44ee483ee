//! CPU time and peak memory of this process.

/// CPU time (user + system) and peak RSS of the calling process.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ProcUsage {
    pub cpu_time_ns: u64,
    pub max_rss_kb: u64,
}

/// Reads this process's resource usage.
pub fn self_usage() -> ProcUsage {
    // SAFETY: zeroed rusage is a valid value; getrusage only writes into it.
    let mut ru: libc::rusage = unsafe { core::mem::zeroed() };
    // SAFETY: RUSAGE_SELF with a valid pointer cannot fail.
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    from_rusage(&ru)
}

/// Converts a kernel `rusage` (from `getrusage` or `wait4`).
pub fn from_rusage(ru: &libc::rusage) -> ProcUsage {
    let tv = |t: libc::timeval| t.tv_sec as u64 * 1_000_000_000 + t.tv_usec as u64 * 1_000;
    ProcUsage {
        cpu_time_ns: tv(ru.ru_utime) + tv(ru.ru_stime),
        max_rss_kb: ru.ru_maxrss as u64,
    }
}
