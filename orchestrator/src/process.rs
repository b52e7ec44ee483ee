//! Child processes: spawn in their own process group, signal the group, reap with resource usage.

use std::path::Path;
use std::process::{Command, Stdio};

use seeker_runtime::procstat::{ProcUsage, from_rusage};

/// How a child ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExitStatus {
    /// Exited with this code.
    Code(i32),
    /// Killed by this signal.
    Signal(i32),
}

impl ExitStatus {
    /// True for exit code 0.
    pub fn success(self) -> bool {
        self == ExitStatus::Code(0)
    }

    fn from_raw(status: i32) -> Self {
        if libc::WIFEXITED(status) {
            ExitStatus::Code(libc::WEXITSTATUS(status))
        } else if libc::WIFSIGNALED(status) {
            ExitStatus::Signal(libc::WTERMSIG(status))
        } else {
            ExitStatus::Code(-1)
        }
    }
}

impl std::fmt::Display for ExitStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ExitStatus::Code(c) => write!(f, "exit {c}"),
            ExitStatus::Signal(s) => write!(f, "signal {s} ({})", signal_name(*s)),
        }
    }
}

/// Short name of a signal number.
pub fn signal_name(sig: i32) -> &'static str {
    match sig {
        libc::SIGHUP => "SIGHUP",
        libc::SIGINT => "SIGINT",
        libc::SIGQUIT => "SIGQUIT",
        libc::SIGILL => "SIGILL",
        libc::SIGABRT => "SIGABRT",
        libc::SIGBUS => "SIGBUS",
        libc::SIGFPE => "SIGFPE",
        libc::SIGKILL => "SIGKILL",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGPIPE => "SIGPIPE",
        libc::SIGTERM => "SIGTERM",
        _ => "?",
    }
}

/// Spawns `exe args…` as the leader of a new process group, with `vars` set, stdin closed, and
/// SIGKILL delivered to it if the orchestrator dies first (so a `kill -9` of `seeker run` leaves no
/// orphans). Returns the pid.
pub fn spawn(exe: &Path, args: &[String], vars: &[(&str, String)]) -> std::io::Result<i32> {
    use std::os::unix::process::CommandExt;
    let mut cmd = Command::new(exe);
    cmd.args(args).stdin(Stdio::null()).process_group(0);
    for (k, v) in vars {
        cmd.env(k, v);
    }
    // SAFETY: prctl is async-signal-safe and touches only the calling (child) process.
    unsafe {
        cmd.pre_exec(|| {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL);
            Ok(())
        });
    }
    let child = cmd.spawn()?;
    // The child is reaped with wait4 (to get its rusage); dropping the handle neither waits nor kills.
    Ok(child.id() as i32)
}

/// Sends `sig` to the process group led by `pid`.
pub fn signal_group(pid: i32, sig: i32) {
    // SAFETY: kill has no memory preconditions; a stale pgid yields ESRCH, which we ignore.
    unsafe { libc::kill(-pid, sig) };
}

/// Reaps one exited child without blocking: `(pid, status, usage)`.
pub fn reap_any() -> Option<(i32, ExitStatus, ProcUsage)> {
    reap(-1, libc::WNOHANG)
}

/// Reaps `pid` if it has exited, without blocking.
pub fn try_reap(pid: i32) -> Option<(i32, ExitStatus, ProcUsage)> {
    reap(pid, libc::WNOHANG)
}

fn reap(pid: i32, flags: i32) -> Option<(i32, ExitStatus, ProcUsage)> {
    let mut status = 0;
    // SAFETY: zeroed rusage is valid; wait4 writes status and rusage we own.
    let mut ru: libc::rusage = unsafe { core::mem::zeroed() };
    let r = unsafe { libc::wait4(pid, &mut status, flags, &mut ru) };
    (r > 0).then(|| (r, ExitStatus::from_raw(status), from_rusage(&ru)))
}

/// CPU time and peak RSS of a live process, from `/proc`.
pub fn live_usage(pid: i32) -> Option<ProcUsage> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    // SAFETY: sysconf has no preconditions.
    let ticks = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as u64;
    let utime: u64 = f.get(11)?.parse().ok()?;
    let stime: u64 = f.get(12)?.parse().ok()?;
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let hwm = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(0);
    Some(ProcUsage {
        cpu_time_ns: (utime + stime) * 1_000_000_000 / ticks,
        max_rss_kb: hwm,
    })
}
