//! The `evsim` command line. See `evsim --help`.

mod cli;

use std::io::Write;
use std::process::ExitCode;

use clap::Parser;

/// The longest error line, in characters.
const MAX_MESSAGE_CHARS: usize = 300;

/// One line for stderr: control characters (a newline in a file name, an escape sequence)
/// shown as `?`, and cut at [`MAX_MESSAGE_CHARS`] with an ellipsis.
fn one_line(message: &str) -> String {
    let mut line: String = message
        .chars()
        .map(|c| if c.is_control() { '?' } else { c })
        .take(MAX_MESSAGE_CHARS)
        .collect();
    if message.chars().nth(MAX_MESSAGE_CHARS).is_some() {
        line.push('…');
    }
    line
}

/// Print an error line; a closed or full stderr cannot be reported anywhere, so it is ignored
/// (`eprintln!` would panic).
fn report(message: &str) {
    let _ = writeln!(std::io::stderr(), "evsim: {}", one_line(message));
}

fn main() -> ExitCode {
    let parsed = match cli::args::Cli::try_parse() {
        Ok(parsed) => parsed,
        Err(err) => {
            use clap::error::ErrorKind;
            if matches!(
                err.kind(),
                ErrorKind::DisplayHelp
                    | ErrorKind::DisplayVersion
                    | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
            ) {
                // Help goes to stdout (or stderr for a missing subcommand); a closed pipe
                // is no error.
                let _ = err.print();
                return if err.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
                    ExitCode::from(2)
                } else {
                    ExitCode::SUCCESS
                };
            }
            // clap's message runs over several lines (usage, a hint); the first names the problem.
            let text = err.to_string();
            let first = text
                .lines()
                .find(|l| !l.trim().is_empty())
                .unwrap_or("invalid arguments");
            report(first.trim_start_matches("error: "));
            return ExitCode::from(2);
        }
    };
    match cli::run(parsed.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(failure) => {
            report(&failure.message);
            ExitCode::from(failure.code)
        }
    }
}
