//! Bounded reads of outside files, for the core and for plugins: only regular files, and never
//! more than a stated number of bytes (so `/dev/zero`, a FIFO or a huge file is a clear error,
//! not a hang or an exhausted memory).

use std::io::Read;
use std::path::{Path, PathBuf};

/// Largest config or weights text read by default (bytes): 16 MiB.
pub const MAX_TEXT_BYTES: u64 = 16 << 20;
/// Largest mesh or point-cloud file read by default (bytes): 1 GiB.
pub const MAX_DATA_BYTES: u64 = 1 << 30;

/// Why a bounded read failed.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// Opening, inspecting or reading failed.
    #[error("cannot read {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// The path is a directory, device, FIFO or socket.
    #[error("cannot read {}: not a regular file", path.display())]
    NotAFile {
        /// The file.
        path: PathBuf,
    },
    /// The file is larger than allowed.
    #[error("cannot read {}: larger than {limit} bytes", path.display())]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// The limit (bytes).
        limit: u64,
    },
    /// The file is not UTF-8 text.
    #[error("cannot read {}: not UTF-8 text", path.display())]
    NotText {
        /// The file.
        path: PathBuf,
    },
}

/// Opens `path` if it is a regular file of at most `limit` bytes.
pub fn open_bounded(path: &Path, limit: u64) -> Result<std::io::Take<std::fs::File>, ReadError> {
    let io = |source| ReadError::Io {
        path: path.to_path_buf(),
        source,
    };
    // Checked before opening: opening a FIFO blocks until a writer appears.
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(ReadError::NotAFile {
            path: path.to_path_buf(),
        });
    }
    if meta.len() > limit {
        return Err(ReadError::TooLarge {
            path: path.to_path_buf(),
            limit,
        });
    }
    let file = std::fs::File::open(path).map_err(io)?;
    // The file may grow after the check: never read past the limit (+1 to detect it).
    Ok(file.take(limit + 1))
}

/// Reads a regular file of at most `limit` bytes.
pub fn read_bounded(path: &Path, limit: u64) -> Result<Vec<u8>, ReadError> {
    let mut reader = open_bounded(path, limit)?;
    let mut bytes = Vec::new();
    reader
        .read_to_end(&mut bytes)
        .map_err(|source| ReadError::Io {
            path: path.to_path_buf(),
            source,
        })?;
    if bytes.len() as u64 > limit {
        return Err(ReadError::TooLarge {
            path: path.to_path_buf(),
            limit,
        });
    }
    Ok(bytes)
}

/// Reads a UTF-8 text file (config, weights) of at most [`MAX_TEXT_BYTES`].
pub fn read_text(path: &Path) -> Result<String, ReadError> {
    String::from_utf8(read_bounded(path, MAX_TEXT_BYTES)?).map_err(|_| ReadError::NotText {
        path: path.to_path_buf(),
    })
}

/// Writes a whole file atomically: a temporary file beside it, flushed to disk, then renamed
/// over it, so a reader (or a crash) never sees it empty or half-written.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    let name = path
        .file_name()
        .ok_or_else(|| std::io::Error::other("no file name"))?
        .to_string_lossy();
    let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_directories_and_large_files_are_refused() {
        assert!(matches!(
            read_text(Path::new("/dev/zero")),
            Err(ReadError::NotAFile { .. })
        ));
        assert!(matches!(
            read_text(Path::new("/")),
            Err(ReadError::NotAFile { .. })
        ));
        let dir = std::env::temp_dir().join(format!("seebelow-fs-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let big = dir.join("big.txt");
        std::fs::write(&big, vec![b'a'; 1000]).unwrap();
        assert!(matches!(
            read_bounded(&big, 999),
            Err(ReadError::TooLarge { limit: 999, .. })
        ));
        assert_eq!(read_bounded(&big, 1000).unwrap().len(), 1000);
        let bad = dir.join("bad.txt");
        std::fs::write(&bad, [0xff, 0xfe]).unwrap();
        assert!(matches!(read_text(&bad), Err(ReadError::NotText { .. })));
        assert!(matches!(
            read_text(&dir.join("missing")),
            Err(ReadError::Io { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn atomic_write_replaces_whole_files() {
        let dir = std::env::temp_dir().join(format!("seebelow-fsw-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("summary.json");
        write_atomic(&p, b"{\"status\": \"running\"}").unwrap();
        write_atomic(&p, b"{}").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"{}");
        // Nothing but the file itself is left behind.
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        // A failed write (no such directory) leaves no temporary file either.
        assert!(write_atomic(&dir.join("missing/x.json"), b"x").is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
