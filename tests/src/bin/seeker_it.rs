//! The `seeker` command line, built inside the test package so its integration tests can spawn it.

fn main() -> std::process::ExitCode {
    seeker_orchestrator::cli::main()
}
