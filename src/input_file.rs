//! Reading an input file (scene, replay, mesh): regular files only, and at most a cap of
//! bytes, so a FIFO, a device or a huge file gives one clear error instead of a hang or an
//! exhausted memory.

use std::io::{self, Read as _};
use std::path::Path;

/// The largest mesh file read, bytes (the bunny is 3 MB).
pub const MAX_MESH_BYTES: u64 = 256 << 20;
/// The largest scene or replay file read, bytes.
pub const MAX_TOML_BYTES: u64 = 4 << 20;

/// The bytes of `path`, a regular file of at most `limit` bytes; `what` ("mesh", "scene",
/// "replay") names the kind of file in the errors, which are one line each.
///
/// The file's type is checked before it is opened: opening a FIFO for reading blocks until
/// something writes to it. The read itself stops after `limit` bytes, for files whose size
/// the metadata does not tell (or that grew since).
pub fn read_capped(path: &Path, limit: u64, what: &str) -> io::Result<Vec<u8>> {
    let meta = std::fs::metadata(path)?;
    check_meta(&meta, limit, what)?;
    let file = std::fs::File::open(path)?;
    // The path may have been replaced between the two looks; check what was opened.
    check_meta(&file.metadata()?, limit, what)?;
    let mut bytes = Vec::with_capacity(meta.len().min(limit) as usize);
    file.take(limit + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(too_large(bytes.len() as u64, limit, what, true));
    }
    Ok(bytes)
}

/// [`read_capped`] as UTF-8 text.
pub fn read_capped_text(path: &Path, limit: u64, what: &str) -> io::Result<String> {
    String::from_utf8(read_capped(path, limit, what)?).map_err(|e| {
        io::Error::new(
            io::ErrorKind::InvalidData,
            format!(
                "not UTF-8 text (invalid byte at offset {})",
                e.utf8_error().valid_up_to()
            ),
        )
    })
}

fn check_meta(meta: &std::fs::Metadata, limit: u64, what: &str) -> io::Result<()> {
    let ft = meta.file_type();
    if !ft.is_file() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!(
                "not a regular file (it is {}); a {what} is read from a regular file only",
                kind_of(&ft)
            ),
        ));
    }
    if meta.len() > limit {
        return Err(too_large(meta.len(), limit, what, false));
    }
    Ok(())
}

fn too_large(size: u64, limit: u64, what: &str, at_least: bool) -> io::Error {
    io::Error::new(
        io::ErrorKind::InvalidData,
        format!(
            "the file is {}{} bytes, over the limit for a {what} (allowed: up to {limit} bytes, {} MiB)",
            if at_least { "more than " } else { "" },
            if at_least { limit } else { size },
            limit >> 20
        ),
    )
}

fn kind_of(ft: &std::fs::FileType) -> &'static str {
    if ft.is_dir() {
        return "a directory";
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt as _;
        if ft.is_fifo() {
            return "a FIFO";
        }
        if ft.is_socket() {
            return "a socket";
        }
        if ft.is_char_device() {
            return "a character device";
        }
        if ft.is_block_device() {
            return "a block device";
        }
    }
    "not a plain file"
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("springbead-input-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        dir.join(name)
    }

    #[test]
    fn reads_a_small_file_and_refuses_a_large_one_and_a_directory() {
        let p = temp("small.txt");
        std::fs::write(&p, b"hello").expect("write");
        assert_eq!(read_capped(&p, 5, "scene").expect("reads"), b"hello");
        let err = read_capped(&p, 4, "scene")
            .expect_err("too large")
            .to_string();
        assert!(
            err.contains("5 bytes") && err.contains("up to 4 bytes"),
            "{err}"
        );
        let dir = p.parent().expect("parent");
        let err = read_capped(dir, 4, "scene")
            .expect_err("a directory")
            .to_string();
        assert!(err.contains("a directory"), "{err}");
    }

    #[cfg(unix)]
    #[test]
    fn refuses_a_character_device_without_reading_it() {
        let err = read_capped(Path::new("/dev/zero"), 1 << 20, "mesh")
            .expect_err("a device")
            .to_string();
        assert!(err.contains("character device"), "{err}");
    }
}
