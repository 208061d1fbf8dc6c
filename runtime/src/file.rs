//! Reading a user's file with a size cap (feature `std`), so that a huge file, `/dev/zero`
//! or an endless pipe is refused at the cap instead of being read until memory runs out.
use std::borrow::ToOwned;
use std::fmt;
use std::fs::File;
use std::io::{self, Read};
use std::path::{Path, PathBuf};
use std::string::String;
use std::vec::Vec;

/// Why [`read_capped`] refused a file.
#[non_exhaustive]
#[derive(Debug)]
pub enum ReadError {
    /// The file could not be opened or read.
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: io::Error,
    },
    /// The file holds more bytes than the cap.
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Its length, when its metadata gives one (a regular file); `None` for a stream
        /// (a pipe, a device) that went past the cap while being read.
        len: Option<u64>,
        /// The cap in bytes.
        cap: u64,
        /// What the file was read as, for the message (`"an agent blob"`).
        what: String,
    },
}

impl fmt::Display for ReadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            // The source's message is part of this one (and `source()` is `None`), so a
            // chain printer such as anyhow's `{:#}` shows it once.
            ReadError::Io { path, source } => {
                write!(f, "could not read {}: {source}", path.display())
            }
            ReadError::TooLarge {
                path,
                len: Some(len),
                cap,
                what,
            } => write!(
                f,
                "{}: {len} bytes is more than the {cap}-byte cap for {what}",
                path.display()
            ),
            ReadError::TooLarge {
                path,
                len: None,
                cap,
                what,
            } => write!(
                f,
                "{}: more than the {cap}-byte cap for {what}",
                path.display()
            ),
        }
    }
}

impl std::error::Error for ReadError {}

/// Reads the whole file at `path`, refusing one of more than `cap` bytes; `what` names the
/// file's role in the message (`"an agent blob"`, `"a config"`).
///
/// A regular file's length is checked before anything is read. Anything else (a pipe, a
/// device such as `/dev/zero`, a file that grows) is read through `Read::take(cap + 1)`, so
/// at most `cap + 1` bytes are ever read or held.
pub fn read_capped(path: &Path, cap: u64, what: &str) -> Result<Vec<u8>, ReadError> {
    let io_error = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    let too_large = |len| ReadError::TooLarge {
        path: path.to_path_buf(),
        len,
        cap,
        what: what.to_owned(),
    };
    let file = File::open(path).map_err(io_error)?;
    let meta = file.metadata().map_err(io_error)?;
    let mut hint = 0;
    if meta.is_file() {
        if meta.len() > cap {
            return Err(too_large(Some(meta.len())));
        }
        hint = meta.len();
    }
    let mut bytes = Vec::with_capacity(usize::try_from(hint).unwrap_or(0));
    file.take(cap.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(io_error)?;
    if bytes.len() as u64 > cap {
        return Err(too_large(None));
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("hgr-runtime-{}-{name}", std::process::id()))
    }

    #[test]
    fn a_file_up_to_the_cap_is_read_whole() {
        let path = scratch("small");
        std::fs::write(&path, b"0123456789").unwrap();
        assert_eq!(
            read_capped(&path, 10, "a test file").unwrap(),
            b"0123456789"
        );
        let e = read_capped(&path, 9, "a test file").unwrap_err();
        assert_eq!(
            e.to_string(),
            format!(
                "{}: 10 bytes is more than the 9-byte cap for a test file",
                path.display()
            )
        );
        std::fs::remove_file(&path).unwrap();
    }

    #[test]
    fn a_missing_file_names_the_path_and_the_cause_once() {
        let path = scratch("missing");
        let text = read_capped(&path, 10, "a test file")
            .unwrap_err()
            .to_string();
        assert!(text.starts_with(&format!("could not read {}: ", path.display())));
        assert!(
            std::error::Error::source(&ReadError::Io {
                path,
                source: io::Error::other("x")
            })
            .is_none()
        );
    }
}
