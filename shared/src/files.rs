//! Bounded reading of the files a user names: a configuration, a reference or torque
//! table, a miss list, a trace. Every one is read through [`read_limited`] with a limit
//! of its kind, so a wrong path (`/dev/zero`, a disk image) ends with an error naming
//! the limit instead of exhausting memory. Depends on nothing else in the crate.

use std::io::Read as _;
use std::path::Path;

/// A configuration file: 1 MiB (the documented default configuration is 6 KiB).
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;
/// A table (`t,<value>` reference or torque table, a miss list): 64 MiB, some three
/// million rows, a 50-minute table at 1 kHz.
pub const MAX_TABLE_BYTES: u64 = 64 << 20;
/// A trace CSV: 160 MiB, a ten-minute 1 kHz run with room to spare.
pub const MAX_TRACE_BYTES: u64 = 160 << 20;

/// The file's text, or an error of kind `InvalidData` naming `limit` when it holds more
/// than `limit` bytes (or is not UTF-8). Reads at most `limit + 1` bytes.
pub fn read_limited(path: &Path, limit: u64) -> std::io::Result<String> {
    let mut text = String::new();
    std::fs::File::open(path)?.take(limit + 1).read_to_string(&mut text)?;
    if text.len() as u64 > limit {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("larger than the {} MiB this kind of file may have", limit >> 20),
        ));
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_endless_file_stops_at_the_limit_with_an_error_naming_it() {
        let e = read_limited(Path::new("/dev/zero"), 1 << 20).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::InvalidData);
        assert!(e.to_string().contains("1 MiB"), "{e}");
    }

    #[test]
    fn a_file_within_the_limit_is_read_whole() {
        let p = std::env::temp_dir().join(format!("lashless-files-{}", std::process::id()));
        std::fs::write(&p, "t,torque\n0,1\n").unwrap();
        assert_eq!(read_limited(&p, 13).unwrap(), "t,torque\n0,1\n");
        assert!(read_limited(&p, 12).is_err());
        let _ = std::fs::remove_file(&p);
    }
}

/// Longest piece of a user's value a message quotes, bytes.
pub const MAX_QUOTED_BYTES: usize = 200;

/// `text` cut to [`MAX_QUOTED_BYTES`] on a character boundary, with `…` when cut: what a
/// message quotes of a value, so a 50 MB line is not echoed back whole.
pub fn clipped(text: &str) -> String {
    if text.len() <= MAX_QUOTED_BYTES {
        return text.to_string();
    }
    let mut end = MAX_QUOTED_BYTES;
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}…", &text[..end])
}

#[cfg(test)]
mod clip_tests {
    use super::*;

    #[test]
    fn a_long_value_is_quoted_to_200_bytes_on_a_char_boundary() {
        assert_eq!(clipped("short"), "short");
        let q = clipped(&"é".repeat(1000));
        assert!(q.len() <= MAX_QUOTED_BYTES + '…'.len_utf8() && q.ends_with('…'), "{}", q.len());
    }
}
