//! Test harness for integration tests that spawn the real `seeker` processes.
//!
//! Every [`TestRun`] has its own iceoryx2 prefix, root path and directory; dropping it kills every
//! process of its namespace and removes what the namespace left in `/dev/shm`, even when the test
//! failed, and then prints the run's log so a failure shows every child's output. It is a module
//! of each test file (`mod harness;`) because cargo exposes the binary's path only to tests.

#![allow(dead_code)] // each test file uses a different part of the harness

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use seeker_runtime::testing::IsolatedEnv;

/// The seeker CLI under test.
pub const SEEKER: &str = env!("CARGO_BIN_EXE_seeker-it");

/// One isolated run directory and namespace.
pub struct TestRun {
    pub iso: IsolatedEnv,
    pub dir: PathBuf,
    log_printed: bool,
}

/// A running `seeker` command.
pub struct Seeker {
    pub child: Child,
    pub log: PathBuf,
}

impl TestRun {
    /// A fresh namespace and directory.
    pub fn new(tag: &str) -> Self {
        let iso = IsolatedEnv::new(tag);
        let dir =
            std::env::temp_dir().join(format!("seeker-it-{}", iso.prefix().trim_end_matches('_')));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create the test directory");
        Self {
            iso,
            dir,
            log_printed: false,
        }
    }

    /// Writes `pipeline.toml` with this run's namespace and `run_extra` in `[run]`, then `services`.
    pub fn pipeline(&self, run_extra: &str, services: &str) -> PathBuf {
        let text = format!(
            "[run]\nname = \"test\"\nipc_prefix = \"{}\"\nipc_root = \"{}\"\n{run_extra}\n\n{services}\n",
            self.iso.prefix(),
            self.iso.env.root.display(),
        );
        let path = self.dir.join("pipeline.toml");
        std::fs::write(&path, text).expect("write pipeline");
        path
    }

    /// `seeker <args>` with output into `seeker.log` in the run directory.
    pub fn start(&self, args: &[&str]) -> Seeker {
        let log = self.dir.join("seeker.log");
        let out = std::fs::File::create(&log).expect("create log");
        let err = out.try_clone().expect("dup log");
        let child = Command::new(SEEKER)
            .args(args)
            .current_dir(&self.dir)
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .env("SEEKER_LOG", "info")
            .spawn()
            .expect("spawn seeker");
        Seeker { child, log }
    }

    /// `seeker run --config pipeline.toml --out <dir>/out <extra…>`.
    pub fn run(&self, extra: &[&str]) -> Seeker {
        let out = self.dir.join("out");
        let mut args = vec![
            "run",
            "--config",
            "pipeline.toml",
            "--out",
            out.to_str().expect("utf-8 path"),
        ];
        args.extend_from_slice(extra);
        self.start(&args)
    }

    /// `seeker replay <file> --config pipeline.toml <args…>` in the run directory, to the end:
    /// its exit code and output.
    pub fn replay(&self, file: &Path, args: &[&str]) -> (i32, String) {
        let out = Command::new(SEEKER)
            .arg("replay")
            .arg(file)
            .args(["--config", "pipeline.toml"])
            .args(args)
            .current_dir(&self.dir)
            .env("SEEKER_LOG", "info")
            .output()
            .expect("run seeker replay");
        let text = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        (out.status.code().unwrap_or(-1), text)
    }

    /// The report written by [`TestRun::run`].
    pub fn report(&self) -> serde_json::Value {
        let path = self.dir.join("out/report.json");
        let text =
            std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        serde_json::from_str(&text).expect("report.json is JSON")
    }

    /// Pids of every live process that belongs to this namespace (the services spawned for it).
    pub fn processes(&self) -> Vec<i32> {
        let needle = format!("SEEKER_IPC_PREFIX={}", self.iso.prefix());
        let Ok(rd) = std::fs::read_dir("/proc") else {
            return Vec::new();
        };
        rd.filter_map(Result::ok)
            .filter_map(|e| e.file_name().to_str()?.parse::<i32>().ok())
            .filter(|pid| {
                let Ok(env) = std::fs::read(format!("/proc/{pid}/environ")) else {
                    return false;
                };
                let zombie = std::fs::read_to_string(format!("/proc/{pid}/stat"))
                    .map(|s| {
                        s.rsplit(')')
                            .next()
                            .is_some_and(|r| r.trim_start().starts_with('Z'))
                    })
                    .unwrap_or(true);
                !zombie && env.split(|&b| b == 0).any(|v| v == needle.as_bytes())
            })
            .collect()
    }

    /// Pid of the live service process named `name`.
    pub fn pid_of(&self, name: &str) -> Option<i32> {
        self.processes().into_iter().find(|pid| {
            std::fs::read(format!("/proc/{pid}/cmdline"))
                .map(|c| {
                    let args: Vec<&[u8]> = c.split(|&b| b == 0).collect();
                    args.windows(2)
                        .any(|w| w[0] == b"--name" && w[1] == name.as_bytes())
                })
                .unwrap_or(false)
        })
    }

    /// `/dev/shm` entries with this namespace's prefix and files under its root path.
    pub fn leftovers(&self) -> Vec<PathBuf> {
        let mut out: Vec<PathBuf> = std::fs::read_dir("/dev/shm")
            .map(|rd| {
                rd.filter_map(Result::ok)
                    .filter(|e| {
                        e.file_name()
                            .to_str()
                            .is_some_and(|f| f.starts_with(self.iso.prefix()))
                    })
                    .map(|e| e.path())
                    .collect()
            })
            .unwrap_or_default();
        walk(&self.iso.env.root, &mut out);
        out
    }

    /// Asserts that nothing of the run is left: no process, no shared memory, no root files.
    pub fn assert_nothing_left(&self) {
        let procs = self.processes();
        assert!(
            procs.is_empty(),
            "processes of the run still alive: {procs:?}"
        );
        let left = self.leftovers();
        assert!(left.is_empty(), "shared memory left behind: {left:?}");
    }

    /// The log so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(self.dir.join("seeker.log")).unwrap_or_default()
    }

    /// Prints the log now (and not again on drop).
    pub fn print_log(&mut self) {
        eprintln!(
            "----- seeker.log ({}) -----\n{}",
            self.dir.display(),
            self.log()
        );
        self.log_printed = true;
    }
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.filter_map(Result::ok) {
        let p = e.path();
        if p.is_dir() {
            walk(&p, out);
        } else {
            out.push(p);
        }
    }
}

impl Drop for TestRun {
    fn drop(&mut self) {
        for pid in self.processes() {
            // SAFETY: signalling a pid has no memory preconditions.
            unsafe { libc::kill(pid, libc::SIGKILL) };
        }
        if std::thread::panicking() && !self.log_printed {
            self.print_log();
        }
        if !std::thread::panicking() {
            let _ = std::fs::remove_dir_all(&self.dir);
        }
        // `iso` drops after this and removes the namespace's shared memory.
    }
}

impl Seeker {
    /// Waits up to `timeout` for the command to exit.
    pub fn wait_timeout(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let until = Instant::now() + timeout;
        loop {
            if let Ok(Some(s)) = self.child.try_wait() {
                return Some(s);
            }
            if Instant::now() >= until {
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Waits for the exit and returns its code, failing the test after `timeout`.
    pub fn exit_code(&mut self, timeout: Duration) -> i32 {
        match self.wait_timeout(timeout) {
            Some(s) => s.code().unwrap_or(-1),
            None => panic!("seeker did not exit within {timeout:?}"),
        }
    }

    /// Sends `sig` to the seeker process.
    pub fn signal(&self, sig: i32) {
        // SAFETY: signalling our own child has no memory preconditions.
        unsafe { libc::kill(self.child.id() as i32, sig) };
    }
}

impl Drop for Seeker {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Polls `cond` every 20 ms until it holds or `timeout` passes.
pub fn wait_until(timeout: Duration, mut cond: impl FnMut() -> bool) -> bool {
    let until = Instant::now() + timeout;
    while Instant::now() < until {
        if cond() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    cond()
}
