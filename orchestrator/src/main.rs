//! `seeker`: runs the navigation pipeline (`seeker run`, the default), one service
//! (`seeker service <role>`), or a benchmark (`seeker bench <what>`).

fn main() -> std::process::ExitCode {
    seeker_orchestrator::cli::main()
}
