//! Reading an input file that must be a regular file: a named pipe would
//! block the open until a writer comes, and `/dev/zero` reads forever.

use std::io::{self, Read};
use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
use std::path::Path;

/// Largest text input (a config or a gains file): both are a few hundred
/// bytes; anything near this size is the wrong file.
pub const MAX_TEXT_BYTES: u64 = 1 << 20;

/// What a file is, in words, when it is not a regular file.
fn kind_of(file_type: &std::fs::FileType) -> Option<&'static str> {
    if file_type.is_file() {
        None
    } else if file_type.is_dir() {
        Some("a directory")
    } else if file_type.is_fifo() {
        Some("a named pipe (FIFO)")
    } else if file_type.is_char_device() {
        Some("a character device")
    } else if file_type.is_block_device() {
        Some("a block device")
    } else if file_type.is_socket() {
        Some("a socket")
    } else {
        Some("not a regular file")
    }
}

/// The regular file at `path`, open for reading, with its metadata: for a
/// reader that takes the file in pieces (a recording larger than memory).
pub fn open_regular(path: &Path) -> io::Result<(std::fs::File, std::fs::Metadata)> {
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)?;
    let meta = file.metadata()?;
    if let Some(kind) = kind_of(&meta.file_type()) {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("it is {kind}, not a regular file"),
        ));
    }
    Ok((file, meta))
}

/// The bytes of the regular file at `path`, at most `limit` of them.
///
/// Opened non-blocking, then checked on the open descriptor, so a FIFO
/// neither hangs the open nor slips in between a check and the read.
pub fn read_regular(path: &Path, limit: Option<u64>) -> io::Result<Vec<u8>> {
    let (file, meta) = open_regular(path)?;
    if let Some(limit) = limit
        && meta.len() > limit
    {
        return Err(io::Error::new(
            io::ErrorKind::InvalidData,
            format!(
                "it is {} bytes, more than the {limit} such a file may have",
                meta.len()
            ),
        ));
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    // A file that grows while it is read is cut at the limit, not read on.
    file.take(limit.unwrap_or(u64::MAX))
        .read_to_end(&mut bytes)?;
    Ok(bytes)
}

/// Like [`read_regular`] for UTF-8 text of at most [`MAX_TEXT_BYTES`].
pub fn read_text(path: &Path) -> io::Result<String> {
    let bytes = read_regular(path, Some(MAX_TEXT_BYTES))?;
    String::from_utf8(bytes)
        .map_err(|_| io::Error::new(io::ErrorKind::InvalidData, "it is not UTF-8 text"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("tandem-input-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn a_regular_file_is_read_whole() {
        let dir = scratch("regular");
        let path = dir.join("a.toml");
        std::fs::write(&path, "x = 1\n").unwrap();
        assert_eq!(read_text(&path).unwrap(), "x = 1\n");
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_named_pipe_is_refused_at_once_without_a_writer() {
        let dir = scratch("fifo");
        let path = dir.join("pipe");
        let c_path = std::ffi::CString::new(path.as_os_str().as_encoded_bytes()).unwrap();
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c_path.as_ptr(), 0o600) }, 0);
        let err = read_regular(&path, None).unwrap_err();
        assert!(err.to_string().contains("named pipe (FIFO)"), "{err}");
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn devices_and_directories_are_named() {
        let zero = read_regular(Path::new("/dev/zero"), None).unwrap_err();
        assert!(zero.to_string().contains("character device"), "{zero}");
        let dir = read_regular(Path::new("/"), None).unwrap_err();
        assert!(dir.to_string().contains("a directory"), "{dir}");
    }

    #[test]
    fn a_text_input_larger_than_its_limit_is_refused() {
        let dir = scratch("large");
        let path = dir.join("big.toml");
        std::fs::write(&path, vec![b'#'; MAX_TEXT_BYTES as usize + 1]).unwrap();
        let err = read_text(&path).unwrap_err();
        assert!(err.to_string().contains("more than the"), "{err}");
        std::fs::remove_dir_all(dir).unwrap();
    }
}
