//! Safe access to an uploaded archive (zip, tar, tar.gz): every entry name is checked before
//! anything is read, and every read is capped by the bytes it actually decompresses, not by what
//! the entry claims. A tar.gz is decompressed once, under the same caps, to a temporary tar
//! beside the upload; entries are then read by offset.

use crate::{FormatError, Limits, Problem};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, Read, Seek};
use std::path::Path;
use std::sync::Mutex;

/// An opened archive whose index has passed the safety checks.
pub struct Archive {
    backend: Backend,
    /// Normalised name → entry index (zip) or data offset (tar), and size.
    entries: BTreeMap<String, (usize, u64)>,
    limits: Limits,
    /// Bytes decompressed so far, against `limits.max_total_bytes`.
    decompressed: Mutex<u64>,
}

impl std::fmt::Debug for Archive {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Archive").field("entries", &self.entries.len()).finish()
    }
}

enum Backend {
    Zip(Mutex<zip::ZipArchive<BufReader<File>>>),
    /// A plain tar; `_temp` keeps the decompressed copy of a tar.gz alive while it is read.
    Tar {
        file: Mutex<File>,
        _temp: Option<tempfile::TempPath>,
    },
}

const ZIP_MAGIC: &[u8] = b"PK\x03\x04";
const EMPTY_ZIP_MAGIC: &[u8] = b"PK\x05\x06";

impl Archive {
    /// Opens `path` and checks its index: entry count, names, symlinks, declared sizes.
    pub fn open(path: &Path, limits: &Limits) -> Result<Archive, FormatError> {
        let display = path.display().to_string();
        let mut file = File::open(path).map_err(|e| FormatError::io(format!("opening {display}"), e))?;
        let mut magic = [0u8; 8];
        let n = read_prefix(&mut file, &mut magic).map_err(|e| FormatError::io(format!("reading {display}"), e))?;
        let magic = &magic[..n];
        if magic.starts_with(&[0x1f, 0x8b]) {
            return Archive::open_tar_gz(path, limits);
        }
        if is_tar(path) {
            let file = File::open(path).map_err(|e| FormatError::io(format!("opening {display}"), e))?;
            return Archive::open_tar(file, None, limits);
        }
        if !(magic.starts_with(ZIP_MAGIC) || magic.starts_with(EMPTY_ZIP_MAGIC)) {
            let found = if magic.starts_with(b"ASTM-E57") {
                "an E57 file".to_string()
            } else if magic.is_empty() {
                "an empty file".to_string()
            } else {
                format!("bytes {:?}", String::from_utf8_lossy(magic))
            };
            return Err(FormatError::invalid(
                Problem::new(format!("not a zip, tar or tar.gz archive: found {found}")).at("byte 0"),
            ));
        }
        let file = File::open(path).map_err(|e| FormatError::io(format!("opening {display}"), e))?;
        let mut zip = zip::ZipArchive::new(BufReader::new(file))
            .map_err(|e| FormatError::invalid(Problem::new(format!("unreadable zip archive: {e}"))))?;
        if zip.len() > limits.max_entries {
            return Err(FormatError::TooLarge(Problem::new(format!(
                "archive has {} entries; the limit is {}",
                zip.len(),
                limits.max_entries
            ))));
        }
        let mut entries = BTreeMap::new();
        let mut problems = Vec::new();
        let mut declared_total: u64 = 0;
        for index in 0..zip.len() {
            let entry = zip
                .by_index_raw(index)
                .map_err(|e| FormatError::invalid(Problem::new(format!("zip entry {index} is unreadable: {e}"))))?;
            let raw_name = entry.name().map(|n| n.to_string()).unwrap_or_else(|_| format!("<entry {index}>"));
            if entry.is_symlink() {
                problems.push(Problem::in_file(&raw_name, "symbolic links are not allowed in an archive"));
                continue;
            }
            if entry.is_dir() {
                continue;
            }
            let size = entry.size();
            let Some(name) = admit(&raw_name, size, limits, &mut problems)? else { continue };
            check_ratio(&name, size, entry.compressed_size(), limits)?;
            declared_total = declared_total.saturating_add(size);
            if entries.insert(name.clone(), (index, size)).is_some() {
                problems.push(Problem::in_file(&name, "the archive holds this name twice"));
            }
        }
        if declared_total > limits.max_total_bytes {
            return Err(FormatError::TooLarge(Problem::new(format!(
                "archive decompresses to {declared_total} bytes; the limit is {}",
                limits.max_total_bytes
            ))));
        }
        if !problems.is_empty() {
            return Err(FormatError::Invalid(problems));
        }
        Ok(Archive { backend: Backend::Zip(Mutex::new(zip)), entries, limits: *limits, decompressed: Mutex::new(0) })
    }

    /// Decompresses a tar.gz to a temporary tar beside it, capped by the bytes actually written
    /// and by the ratio to the compressed size, then opens that.
    fn open_tar_gz(path: &Path, limits: &Limits) -> Result<Archive, FormatError> {
        let display = path.display().to_string();
        let compressed = std::fs::metadata(path).map_err(|e| FormatError::io(format!("reading {display}"), e))?.len();
        let dir = path.parent().unwrap_or(Path::new("."));
        let mut temp =
            tempfile::NamedTempFile::new_in(dir).map_err(|e| FormatError::io("creating a temporary tar", e))?;
        let file = File::open(path).map_err(|e| FormatError::io(format!("opening {display}"), e))?;
        let cap = limits.max_total_bytes.saturating_add(limits.max_entries as u64 * 1024);
        let mut gz = flate2::read::GzDecoder::new(BufReader::new(file)).take(cap + 1);
        let written = std::io::copy(&mut gz, temp.as_file_mut())
            .map_err(|e| FormatError::invalid(Problem::new(format!("the gzip stream is corrupt or truncated: {e}"))))?;
        if written > cap {
            return Err(FormatError::TooLarge(Problem::new(format!(
                "the tar.gz decompresses to more than {cap} bytes"
            ))));
        }
        check_ratio("the tar.gz", written, compressed, limits)?;
        let (file, temp_path) = temp.into_parts();
        Archive::open_tar(file, Some(temp_path), limits)
    }

    fn open_tar(file: File, temp: Option<tempfile::TempPath>, limits: &Limits) -> Result<Archive, FormatError> {
        let mut entries = BTreeMap::new();
        let mut problems = Vec::new();
        let mut total: u64 = 0;
        let mut reader = file.try_clone().map_err(|e| FormatError::io("reading the tar", e))?;
        reader.seek(std::io::SeekFrom::Start(0)).map_err(|e| FormatError::io("reading the tar", e))?;
        let mut tar = tar::Archive::new(reader);
        let bad = |e: std::io::Error| FormatError::invalid(Problem::new(format!("unreadable tar archive: {e}")));
        for (index, entry) in tar.entries().map_err(bad)?.enumerate() {
            if index >= limits.max_entries {
                return Err(FormatError::TooLarge(Problem::new(format!(
                    "archive has more than {} entries",
                    limits.max_entries
                ))));
            }
            let entry = entry.map_err(bad)?;
            let raw_name = String::from_utf8_lossy(&entry.path_bytes()).into_owned();
            let kind = entry.header().entry_type();
            if kind.is_symlink() || kind.is_hard_link() {
                problems.push(Problem::in_file(&raw_name, "links are not allowed in an archive"));
                continue;
            }
            if kind.is_dir()
                || kind.is_pax_global_extensions()
                || kind.is_pax_local_extensions()
                || kind.is_gnu_longname()
            {
                continue;
            }
            if !kind.is_file() {
                problems.push(Problem::in_file(&raw_name, "only regular files are allowed in an archive"));
                continue;
            }
            let size = entry.size();
            let Some(name) = admit(&raw_name, size, limits, &mut problems)? else { continue };
            total = total.saturating_add(size);
            if entries.insert(name.clone(), (entry.raw_file_position() as usize, size)).is_some() {
                problems.push(Problem::in_file(&name, "the archive holds this name twice"));
            }
        }
        if total > limits.max_total_bytes {
            return Err(FormatError::TooLarge(Problem::new(format!(
                "archive holds {total} bytes; the limit is {}",
                limits.max_total_bytes
            ))));
        }
        if !problems.is_empty() {
            return Err(FormatError::Invalid(problems));
        }
        Ok(Archive {
            backend: Backend::Tar { file: Mutex::new(file), _temp: temp },
            entries,
            limits: *limits,
            decompressed: Mutex::new(0),
        })
    }

    pub fn contains(&self, name: &str) -> bool {
        normalise_entry_name(name).is_ok_and(|n| self.entries.contains_key(&n))
    }

    /// The size an entry declares it decompresses to.
    pub fn declared_size(&self, name: &str) -> Option<u64> {
        normalise_entry_name(name).ok().and_then(|n| self.entries.get(&n)).map(|&(_, size)| size)
    }

    /// Entry names (normalised), sorted.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.entries.keys().map(String::as_str)
    }

    /// Reads a whole entry, never decompressing more than its declared size, the per-entry cap or
    /// the archive's remaining budget.
    pub fn read(&self, name: &str) -> Result<Vec<u8>, FormatError> {
        self.read_capped(name, u64::MAX)
    }

    /// Reads at most `max` bytes from the start of an entry (for header checks).
    pub fn read_prefix(&self, name: &str, max: u64) -> Result<Vec<u8>, FormatError> {
        self.read_capped(name, max)
    }

    fn read_capped(&self, name: &str, max: u64) -> Result<Vec<u8>, FormatError> {
        let key = normalise_entry_name(name).map_err(|m| FormatError::invalid(Problem::in_file(name, m)))?;
        let &(index, declared) = self
            .entries
            .get(&key)
            .ok_or_else(|| FormatError::invalid(Problem::in_file(name, "no such file in the archive")))?;
        let want = declared.min(max);
        let budget = {
            let used = *self.decompressed.lock().unwrap_or_else(|e| e.into_inner());
            self.limits.max_total_bytes.saturating_sub(used)
        };
        if want > budget {
            return Err(FormatError::TooLarge(Problem::in_file(
                name,
                format!(
                    "reading it would pass the archive's limit of {} decompressed bytes",
                    self.limits.max_total_bytes
                ),
            )));
        }
        let mut bytes = Vec::with_capacity(want.min(64 << 20) as usize);
        // Read one byte past the declared size to catch an entry that lies about its size.
        let limit = if max == u64::MAX { declared + 1 } else { want };
        let unreadable =
            |e: &dyn std::fmt::Display| FormatError::invalid(Problem::in_file(name, format!("cannot decompress: {e}")));
        match &self.backend {
            Backend::Zip(zip) => {
                let mut zip = zip.lock().unwrap_or_else(|e| e.into_inner());
                let entry = zip.by_index(index).map_err(|e| unreadable(&e))?;
                entry.take(limit).read_to_end(&mut bytes).map_err(|e| unreadable(&e))?;
            }
            Backend::Tar { file, .. } => {
                // A tar entry is exactly its size; `index` is its data offset.
                let mut file = file.lock().unwrap_or_else(|e| e.into_inner());
                file.seek(std::io::SeekFrom::Start(index as u64)).map_err(|e| unreadable(&e))?;
                (&mut *file).take(limit.min(declared)).read_to_end(&mut bytes).map_err(|e| unreadable(&e))?;
            }
        }
        if max == u64::MAX && bytes.len() as u64 != declared {
            return Err(FormatError::invalid(Problem::in_file(
                name,
                format!(
                    "entry declares {declared} bytes but decompresses to {}{}",
                    if bytes.len() as u64 > declared { "more than " } else { "" },
                    bytes.len().min(declared as usize)
                ),
            )));
        }
        *self.decompressed.lock().unwrap_or_else(|e| e.into_inner()) += bytes.len() as u64;
        Ok(bytes)
    }
}

/// A POSIX tar has `ustar` at byte 257 of its first header.
pub(crate) fn is_tar(path: &Path) -> bool {
    let mut head = [0u8; 265];
    File::open(path).and_then(|mut f| f.read_exact(&mut head)).is_ok() && &head[257..262] == b"ustar"
}

fn read_prefix(file: &mut File, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match file.read(&mut buf[n..])? {
            0 => break,
            k => n += k,
        }
    }
    Ok(n)
}

fn check_ratio(name: &str, size: u64, compressed: u64, limits: &Limits) -> Result<(), FormatError> {
    if size > limits.ratio_floor_bytes && size as f64 > limits.max_ratio * compressed.max(1) as f64 {
        return Err(FormatError::TooLarge(Problem::in_file(
            name,
            format!(
                "entry expands {size} bytes from {compressed} (ratio {:.0}); the limit is {:.0} (zip bomb?)",
                size as f64 / compressed.max(1) as f64,
                limits.max_ratio
            ),
        )));
    }
    Ok(())
}

/// An entry's normalised name, or `None` with the problem recorded; an entry larger than the
/// per-entry cap stops the whole archive (zip and tar alike).
fn admit(
    raw_name: &str,
    size: u64,
    limits: &Limits,
    problems: &mut Vec<Problem>,
) -> Result<Option<String>, FormatError> {
    let name = match normalise_entry_name(raw_name) {
        Ok(name) => name,
        Err(message) => {
            problems.push(Problem::in_file(raw_name, message));
            return Ok(None);
        }
    };
    if size > limits.max_entry_bytes {
        return Err(FormatError::TooLarge(Problem::in_file(
            &name,
            format!("entry holds {size} bytes; the limit is {}", limits.max_entry_bytes),
        )));
    }
    Ok(Some(name))
}

/// A relative, forward-slash path with no `.`/`..` segments, or a message saying why not.
pub(crate) fn normalise_entry_name(raw: &str) -> Result<String, String> {
    if raw.contains('\0') {
        return Err("entry name contains a NUL byte".into());
    }
    let unified = raw.replace('\\', "/");
    if unified.starts_with('/') || unified.as_bytes().get(1) == Some(&b':') {
        return Err("absolute paths are not allowed in an archive".into());
    }
    let mut parts = Vec::new();
    for part in unified.split('/') {
        match part {
            "" | "." => {}
            ".." => return Err("path leaves the archive root (`..`)".into()),
            p => parts.push(p),
        }
    }
    if parts.is_empty() {
        return Err("empty entry name".into());
    }
    Ok(parts.join("/"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_normalised_or_refused() {
        assert_eq!(normalise_entry_name("./scans//a.ply").as_deref(), Ok("scans/a.ply"));
        assert_eq!(normalise_entry_name("scans\\a.ply").as_deref(), Ok("scans/a.ply"));
        assert!(normalise_entry_name("../etc/passwd").is_err());
        assert!(normalise_entry_name("a/../../b").is_err());
        assert!(normalise_entry_name("/etc/passwd").is_err());
        assert!(normalise_entry_name("C:/Windows").is_err());
    }
}
