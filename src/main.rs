//! The rollplant command line: parses the arguments and hands them to the commands' room.

use clap::Parser;

fn main() -> std::process::ExitCode {
    // Die quietly on a closed pipe (`rollplant ... | head`), as command-line tools do.
    // SAFETY: setting a signal disposition at start-up, before any thread exists.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    let cli = rollplant::commands::Cli::parse();
    rollplant::commands::exit_code(rollplant::commands::run(cli.command))
}
