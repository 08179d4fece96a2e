//! The `springbead` program: the command line of [`springbead::cli`], its one-line errors
//! and its exit code.

use std::process::ExitCode;

use clap::Parser as _;

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info"))
        .format_timestamp(None)
        .init();
    // Usage errors keep clap's own report (the error, the usage line, a hint; exit code 2);
    // the one-line rule is for errors about files, fields and ranges.
    let cli = springbead::cli::Cli::parse();
    match springbead::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("springbead: error: {e:#}");
            ExitCode::from(2)
        }
    }
}
