//! What every subcommand shares: the `out!` macro for results on stdout and the file
//! helpers with their error mapping.

use std::path::Path;

use lashless_process::runtime::RunError;

/// `println!` for lashctl's results: a reader that closed stdout (`lashctl metrics x |
/// head -2`) ends the output quietly instead of a panic; other write errors fail the
/// command (exit 1). Returns from the enclosing function on failure.
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::common::output::write_stdout(format_args!($($arg)*))?
    };
}
pub(crate) use out;

/// Writes one line to stdout; a closed pipe is not an error.
pub(crate) fn write_stdout(args: std::fmt::Arguments<'_>) -> Result<(), RunError> {
    use std::io::Write as _;
    match writeln!(std::io::stdout().lock(), "{args}") {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(RunError::runtime(e)),
        _ => Ok(()),
    }
}

/// A table the user named (at most `files::MAX_TABLE_BYTES`).
pub(crate) fn read(path: &Path) -> Result<String, RunError> {
    lashless::files::read_limited(path, lashless::files::MAX_TABLE_BYTES)
        .map_err(|source| RunError::Read { path: path.into(), source })
}

pub(crate) fn write(path: &Path, text: &str) -> Result<(), RunError> {
    std::fs::write(path, text).map_err(|source| RunError::Write { path: path.into(), source })
}
