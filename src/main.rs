//! The `springbead` program: the command line of [`springbead::cli`], its one-line errors
//! and its exit code.

use std::process::ExitCode;

use clap::Parser as _;

/// The log levels without `RUST_LOG`: springbead's own news, and only the warnings of the
/// libraries (splashsurf reports every mesh it makes at info).
const DEFAULT_LOG_FILTER: &str = "warn,springbead=info";

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or(DEFAULT_LOG_FILTER))
        .format_timestamp(None)
        .init();
    // Usage errors keep clap's own report (the error, the usage line, a hint; exit code 2);
    // the one-line rule is for errors about files, fields and ranges.
    let cli = springbead::cli::Cli::parse();
    // Before any thread starts (it may set an environment variable), after the parse (which
    // may end the process, and with it the folder's removal).
    let _runtime = springbead::cli::private_runtime_dir();
    springbead::cli::catch_signals();
    match springbead::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("springbead: error: {e:#}");
            ExitCode::from(springbead::cli::exit_code(&e))
        }
    }
}
