//! Room in the shared-memory filesystem. iceoryx2 sizes a segment with
//! `ftruncate` and touches it afterwards: on a tmpfs too small for it the
//! first touch is SIGBUS, not an error. So each segment's size is checked
//! against the free space before it is created, and a SIGBUS that still
//! comes (another process took the space meanwhile) is reported as what it
//! is, with exit 2, instead of "Bus error".

use std::path::Path;

const MIB: f64 = 1024.0 * 1024.0;

/// Free and total bytes of a filesystem.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Space {
    pub free: u64,
    pub total: u64,
}

/// A whole run (master, slave and recorder, at any rate: the segments are
/// sized by buffer lengths, not by the rate), measured in
/// `tests/hostile.rs`, for the message.
pub const RUN_NEED_MIB: u64 = 48;

/// A segment that does not fit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "{what} needs {need:.1} MiB in {dir}, {free:.1} MiB free (of {total:.1} MiB); a whole run \
     needs about {RUN_NEED_MIB} MiB there: free some, or give the container more \
     (docker run --shm-size=64m)",
    need = *need as f64 / MIB,
    free = space.free as f64 / MIB,
    total = space.total as f64 / MIB
)]
pub struct ShortOfSpace {
    pub what: String,
    pub dir: String,
    pub need: u64,
    pub space: Space,
}

/// Room kept beside each segment for the small ones that follow it (the
/// connections to each subscriber, 80–250 KB each).
pub const HEADROOM: u64 = 1 << 20;

/// Whether a segment of `need` bytes, plus [`HEADROOM`], fits in `space`.
pub fn check(what: &str, dir: &str, need: u64, space: Space) -> Result<(), ShortOfSpace> {
    if need.saturating_add(HEADROOM) <= space.free {
        Ok(())
    } else {
        Err(ShortOfSpace {
            what: what.to_string(),
            dir: dir.to_string(),
            need: need.saturating_add(HEADROOM),
            space,
        })
    }
}

/// The free and total space of the filesystem at `dir`, by statfs(2),
/// which is a plain system call and so may also run in a signal handler
/// (glibc's statvfs reads /proc/mounts).
pub fn space_of(dir: &Path) -> Option<Space> {
    let c_dir = std::ffi::CString::new(dir.as_os_str().as_encoded_bytes()).ok()?;
    space_of_c(&c_dir)
}

fn space_of_c(dir: &std::ffi::CStr) -> Option<Space> {
    // SAFETY: statfs fills the zeroed struct; the path is NUL-terminated.
    let mut stat: libc::statfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statfs(dir.as_ptr(), &mut stat) } != 0 {
        return None;
    }
    let block = stat.f_bsize as u64;
    Some(Space {
        free: stat.f_bavail as u64 * block,
        total: stat.f_blocks as u64 * block,
    })
}

/// Checks a segment of `need` bytes against the free space of `dir` now.
/// A filesystem that cannot be asked is not refused: iceoryx2 will say.
pub fn require(what: &str, dir: &str, need: u64) -> Result<(), ShortOfSpace> {
    match space_of(Path::new(dir)) {
        Some(space) => check(what, dir, need, space),
        None => Ok(()),
    }
}

/// The text the SIGBUS handler writes, fixed at install time.
static BUS_MESSAGE: std::sync::OnceLock<(Vec<u8>, std::ffi::CString)> = std::sync::OnceLock::new();

/// From now on a SIGBUS ends the process with exit 2 and a message naming
/// the shared-memory filesystem and its free space. The only memory this
/// process maps that a fault can hit is iceoryx2's shared memory.
pub fn report_bus_errors(program: &str, dir: &str) {
    let message = format!(
        "{program}: error: bus error in shared memory: {dir} ran out of space while a segment \
         was in use (a whole run needs about {RUN_NEED_MIB} MiB there; free some, or give the \
         container more: docker run --shm-size=64m); free now: "
    );
    let Ok(c_dir) = std::ffi::CString::new(dir) else {
        return;
    };
    if BUS_MESSAGE.set((message.into_bytes(), c_dir)).is_err() {
        return;
    }
    // SAFETY: the action only calls async-signal-safe functions (write,
    // statfs, _exit) on data fixed before it was installed.
    let _ = unsafe { signal_hook::low_level::register(libc::SIGBUS, on_bus_error) };
}

fn on_bus_error() {
    let Some((message, dir)) = BUS_MESSAGE.get() else {
        return;
    };
    let mut tail = [0u8; 32];
    let tail_len = match space_of_c(dir) {
        Some(space) => format_kib(space.free / 1024, &mut tail),
        None => 0,
    };
    // SAFETY: write and _exit are async-signal-safe; the buffers live.
    unsafe {
        libc::write(2, message.as_ptr().cast(), message.len());
        libc::write(2, tail.as_ptr().cast(), tail_len);
        libc::_exit(2);
    }
}

/// `"<n> KiB\n"` into `out` without allocating; returns the length.
fn format_kib(mut n: u64, out: &mut [u8; 32]) -> usize {
    let mut digits = [0u8; 20];
    let mut len = 0;
    loop {
        digits[len] = b'0' + (n % 10) as u8;
        len += 1;
        n /= 10;
        if n == 0 {
            break;
        }
    }
    for i in 0..len {
        out[i] = digits[len - 1 - i];
    }
    out[len..len + 5].copy_from_slice(b" KiB\n");
    len + 5
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: Space = Space {
        free: 3 << 20,
        total: 16 << 20,
    };

    #[test]
    fn a_segment_that_fits_with_its_headroom_is_taken() {
        assert_eq!(check("s", "/dev/shm", 2 << 20, SMALL), Ok(()));
    }

    #[test]
    fn a_segment_that_does_not_fit_names_need_free_and_directory() {
        let err = check("tandem-master, service x", "/dev/shm", 15 << 20, SMALL).unwrap_err();
        let text = err.to_string();
        assert!(
            text.starts_with("tandem-master, service x needs 16.0 MiB in /dev/shm"),
            "{text}"
        );
        assert!(text.contains("3.0 MiB free (of 16.0 MiB)"), "{text}");
        let just_over = check("s", "/dev/shm", (2 << 20) + 1, SMALL);
        assert!(just_over.is_err(), "the headroom is kept");
    }

    #[test]
    fn kibibytes_are_formatted_without_allocating() {
        let mut out = [0u8; 32];
        let len = format_kib(0, &mut out);
        assert_eq!(&out[..len], b"0 KiB\n");
        let len = format_kib(u64::MAX, &mut out);
        assert_eq!(&out[..len], format!("{} KiB\n", u64::MAX).as_bytes());
    }

    #[test]
    fn this_machines_shared_memory_has_a_size() {
        let space = space_of(Path::new("/dev/shm")).expect("statfs /dev/shm");
        assert!(space.total > 0 && space.free <= space.total, "{space:?}");
    }
}
