//! The one way every output is written: whole, into a temporary file beside the target, then
//! renamed over it, so an interrupted run or a full disk leaves the old file or the complete new
//! one, never a partial file under the real name.
//!
//! The temporary file is `.NAME.PID.RANDOM.part` in the target's folder, created with
//! `create_new` (`O_CREAT|O_EXCL`: it never opens an existing file and never follows a symbolic
//! link, so a link planted in a shared folder cannot send the write elsewhere) under a name no one
//! can guess in advance. A target that exists but is not a regular file (a device, a FIFO, a
//! socket, a symbolic link or a folder) is refused: the rename would replace it with a file.
//! Temporary files of ours that an earlier, killed run left behind (its process gone, the file a
//! minute old) are removed on the next write to the same name.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use crate::error::{Error, Result};

/// How old a temporary file of a process that is gone must be before it is removed (a writer on
/// another machine sharing the folder holds its file for seconds, not minutes).
const STALE_AFTER: Duration = Duration::from_secs(60);

/// Without a process table to ask (not Linux), how old a temporary file must be to be removed.
const STALE_AFTER_UNKNOWN: Duration = Duration::from_secs(24 * 3600);

/// The longest prefix of the target's name kept in the temporary name (with the process id and
/// the random part it stays within the usual 255-byte limit on a file name).
const MAX_PREFIX_BYTES: usize = 200;

/// Checks that `p` may be written: absent (a new file) or a regular file; an error saying what
/// it is and what to do otherwise.
pub fn check_target(p: &Path) -> Result<()> {
    let meta = match std::fs::symlink_metadata(p) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(Error::write(p, e)),
    };
    let t = meta.file_type();
    if t.is_file() {
        return Ok(());
    }
    let what = if t.is_dir() {
        "it is a folder; give a file name (e.g. inside that folder)".to_string()
    } else if t.is_symlink() {
        let to = std::fs::read_link(p)
            .map(|l| format!(" (to '{}')", l.display()))
            .unwrap_or_default();
        format!(
            "it is a symbolic link{to}, which the write would replace with a file; give the \
             real file's path, or remove the link first"
        )
    } else {
        format!(
            "it is {}, not a file; the write would replace it: give the path of a regular file \
             (a new one, or one to overwrite)",
            special_kind(&meta)
        )
    };
    Err(Error::write(p, what))
}

/// "a device", "a FIFO (named pipe)", "a socket": what a special file is, in words.
fn special_kind(meta: &std::fs::Metadata) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        let t = meta.file_type();
        if t.is_fifo() {
            return "a FIFO (named pipe)";
        }
        if t.is_socket() {
            return "a socket";
        }
        if t.is_char_device() || t.is_block_device() {
            return "a device";
        }
    }
    let _ = meta;
    "a special file (a device, FIFO or socket)"
}

/// The folder `p` goes in (`.` for a bare file name).
pub fn folder_of(p: &Path) -> &Path {
    p.parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// The start of the temporary names for `p`: `.NAME.` (NAME cut to [`MAX_PREFIX_BYTES`]).
fn temp_prefix(p: &Path) -> String {
    let name = p
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut end = name.len().min(MAX_PREFIX_BYTES);
    while !name.is_char_boundary(end) {
        end -= 1;
    }
    format!(".{}.", &name[..end])
}

/// 64 bits no other process can predict: std's per-process random hash keys (seeded from the
/// operating system) over the time, the process id and a counter.
fn random_tag() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    let now = SystemTime::now()
        .duration_since(SystemTime::UNIX_EPOCH)
        .unwrap_or_default();
    h.write_u128(now.as_nanos());
    h.write_u32(std::process::id());
    h.write_u64(COUNTER.fetch_add(1, Ordering::Relaxed));
    h.finish()
}

/// A new, empty temporary file beside `p`, created exclusively (never an existing file or a
/// link), and its path.
fn create_temp(p: &Path) -> Result<(PathBuf, File)> {
    let dir = folder_of(p);
    let prefix = temp_prefix(p);
    let mut last = None;
    for _ in 0..8 {
        let tmp = dir.join(format!(
            "{prefix}{}.{:016x}.part",
            std::process::id(),
            random_tag()
        ));
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
        {
            Ok(f) => return Ok((tmp, f)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => last = Some(e),
            Err(e) => return Err(Error::write(p, e)),
        }
    }
    Err(Error::write(
        p,
        last.map_or_else(|| "no temporary name was free".into(), |e| e.to_string()),
    ))
}

/// Checks, before any work, that `p` can be written: a regular file or a new path
/// ([`check_target`]), in a folder that exists (or can be made) where a file can be created (a
/// temporary file is made and removed, as [`write_file`] will).
pub fn check_writable(p: &Path) -> Result<()> {
    check_target(p)?;
    make_folder(p)?;
    // (The file is closed at the end of the block, before it is removed.)
    let tmp = {
        let (tmp, _file) = create_temp(p)?;
        tmp
    };
    let _ = std::fs::remove_file(&tmp);
    Ok(())
}

/// Writes `bytes` to `p`, creating the folder: into a temporary file beside it, flushed to the
/// disk, then renamed over `p` (see the module docs).
pub fn write_file(p: &Path, bytes: &[u8]) -> Result<()> {
    check_target(p)?;
    make_folder(p)?;
    let dir = folder_of(p);
    remove_stale(p);
    // (Written, flushed and closed in the block, then renamed.)
    let (tmp, written) = {
        let (tmp, mut f) = create_temp(p)?;
        let written = f.write_all(bytes).and_then(|()| f.sync_all());
        (tmp, written)
    };
    let res = written.and_then(|()| std::fs::rename(&tmp, p));
    if let Err(e) = res {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::write(p, e));
    }
    // The rename itself reaches the disk with the folder's entry (best effort: not every
    // system can open a folder).
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// Makes the folder `p` goes in, if it is missing; an error naming the folder otherwise.
fn make_folder(p: &Path) -> Result<()> {
    let dir = folder_of(p);
    if dir.is_dir() {
        return Ok(());
    }
    std::fs::create_dir_all(dir).map_err(|e| {
        Error::write(
            p,
            format!(
                "its folder '{}' is missing and could not be made ({e}); give a folder that \
                 exists, or one that can be made",
                dir.display()
            ),
        )
    })
}

/// Removes the temporary files for `p` that a run now gone left behind: regular files named
/// `.NAME.PID.part` (older builds) or `.NAME.PID.RANDOM.part`, whose process no longer runs and
/// which are at least [`STALE_AFTER`] old. Failures are ignored (the write goes on).
fn remove_stale(p: &Path) {
    let Ok(entries) = std::fs::read_dir(folder_of(p)) else {
        return;
    };
    let prefix = temp_prefix(p);
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(pid) = name.to_str().and_then(|n| temp_pid(n, &prefix)) else {
            continue;
        };
        let Ok(meta) = entry.path().symlink_metadata() else {
            continue;
        };
        let age = meta
            .modified()
            .ok()
            .and_then(|m| SystemTime::now().duration_since(m).ok())
            .unwrap_or_default();
        let stale = meta.is_file()
            && pid != std::process::id()
            && match process_alive(pid) {
                Some(alive) => !alive && age >= STALE_AFTER,
                None => age >= STALE_AFTER_UNKNOWN,
            };
        if stale {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// The process id in a temporary name of ours (`{prefix}PID.part` or `{prefix}PID.HEX16.part`).
fn temp_pid(name: &str, prefix: &str) -> Option<u32> {
    let middle = name.strip_prefix(prefix)?.strip_suffix(".part")?;
    let (pid, tag) = match middle.split_once('.') {
        Some((pid, tag)) => (pid, Some(tag)),
        None => (middle, None),
    };
    if let Some(tag) = tag {
        if tag.len() != 16 || !tag.bytes().all(|b| b.is_ascii_hexdigit()) {
            return None;
        }
    }
    if pid.is_empty() || !pid.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    pid.parse().ok()
}

/// Whether process `pid` runs on this machine, where the process table can be read (Linux's
/// `/proc`); `None` elsewhere.
fn process_alive(pid: u32) -> Option<bool> {
    let proc = Path::new("/proc");
    if !proc.join("self").exists() {
        return None;
    }
    Some(proc.join(pid.to_string()).exists())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temp_names_parse_back_and_others_do_not() {
        let p = Path::new("out/pano.json");
        let prefix = temp_prefix(p);
        assert_eq!(prefix, ".pano.json.");
        assert_eq!(temp_pid(".pano.json.123.part", &prefix), Some(123));
        assert_eq!(
            temp_pid(".pano.json.123.00ff00ff00ff00ff.part", &prefix),
            Some(123)
        );
        for other in [
            ".pano.json.part",
            ".pano.json.12a.part",
            ".pano.json.123.xyz.part",
            ".pano.json.123.00ff00ff00ff00ff.tmp",
            ".pano.jsonx.123.part",
            ".other.json.123.part",
        ] {
            assert_eq!(temp_pid(other, &prefix), None, "{other}");
        }
    }

    #[test]
    fn long_names_keep_the_temporary_name_short() {
        let long = "é".repeat(200) + ".png";
        let prefix = temp_prefix(Path::new(&long));
        assert!(prefix.len() <= MAX_PREFIX_BYTES + 2, "{}", prefix.len());
    }

    #[test]
    fn two_temporary_names_differ() {
        assert_ne!(random_tag(), random_tag());
    }
}
