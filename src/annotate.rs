//! Annotations of failure cases: a time range of a sample, a tag, a note, the checkpoint it was
//! seen with, and when. One human-readable JSON file beside the dataset
//! (`behave-annotations.json`, with a schema version), rewritten atomically on every change.
//!
//! Safety: a file that cannot be read, or that a newer behave wrote, is refused and never
//! overwritten. Two windows on the same dataset do not drop each other's edits: every change is
//! applied to the file as it is on disk at that moment (re-read when it changed since we last
//! saw it), so concurrent additions, edits and deletions of different annotations all survive;
//! [`Store::changed_on_disk`] tells the window to show the other's changes.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// The file's format version; a file with a larger one is refused.
pub const SCHEMA_VERSION: u32 = 1;
pub const FILE_NAME: &str = "behave-annotations.json";

/// The default tags (a file may define its own set).
pub const DEFAULT_TAGS: [&str; 8] =
    ["wrong behaviour", "too late", "too early", "jitter", "joint limit", "implausible pose", "did not return to rest", "other"];

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Annotation {
    /// Unique in the file (random, so that two windows never pick the same).
    pub id: u64,
    /// The sample's name, e.g. `P003A005S001`.
    pub sample: String,
    /// First and last frame of the range (10 Hz), inclusive.
    pub start_frame: usize,
    pub end_frame: usize,
    pub tag: String,
    #[serde(default)]
    pub note: String,
    /// The checkpoint the behaviour was seen with (None: the ground truth).
    #[serde(default)]
    pub checkpoint: Option<String>,
    /// Creation and last change, seconds since the Unix epoch (UTC), and the same as text.
    pub created_unix: u64,
    pub modified_unix: u64,
    #[serde(default)]
    pub modified: String,
    /// The rule that proposed it (`behave annotations suggest`: a [`crate::suggest::FailureKind`]
    /// name), kept when it is accepted, rejected or retagged; `None` for one made by hand.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub suggestion: Option<String>,
}

impl Annotation {
    /// A new annotation of `sample`'s frames `range` (inclusive), made at `now` (Unix seconds),
    /// with no note, checkpoint or rule.
    pub fn new(id: u64, sample: &str, range: (usize, usize), tag: &str, now: u64) -> Annotation {
        Annotation {
            id,
            sample: sample.to_string(),
            start_frame: range.0,
            end_frame: range.1,
            tag: tag.to_string(),
            note: String::new(),
            checkpoint: None,
            created_unix: now,
            modified_unix: now,
            modified: utc_text(now),
            suggestion: None,
        }
    }

    /// Proposed by a rule and neither accepted nor rejected yet (tag `suggested:<kind>`).
    pub fn is_suggested(&self) -> bool {
        self.tag.starts_with(crate::suggest::SUGGESTED)
    }

    /// A rejected suggestion (tag `rejected:<kind>`): kept so it is not proposed again.
    pub fn is_rejected(&self) -> bool {
        self.tag.starts_with(crate::suggest::REJECTED)
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AnnotationFile {
    pub schema_version: u32,
    pub tags: Vec<String>,
    pub annotations: Vec<Annotation>,
}

impl Default for AnnotationFile {
    fn default() -> Self {
        AnnotationFile {
            schema_version: SCHEMA_VERSION,
            tags: DEFAULT_TAGS.iter().map(|t| t.to_string()).collect(),
            annotations: Vec::new(),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum AnnotateError {
    #[error("{path}: cannot read the annotations: {message} (the file is left as it is)")]
    Unreadable { path: PathBuf, message: String },
    #[error("{path}: written by a newer behave (schema {found}, this one reads {SCHEMA_VERSION}); left as it is")]
    NewerSchema { path: PathBuf, found: u32 },
    #[error("{path}: cannot save the annotations: {message} (the previous file is intact)")]
    Write { path: PathBuf, message: String },
    #[error("no annotation {0}")]
    NoSuchAnnotation(u64),
    #[error("{0}")]
    Invalid(String),
}

/// One change, as applied to whatever the file holds at the time.
#[derive(Clone, Debug, PartialEq)]
enum Change {
    Put(Annotation),
    Delete(u64),
    PutMany(Vec<Annotation>),
    DeleteMany(Vec<u64>),
}

/// How a store writes its file (tests inject failures).
pub type Writer = Box<dyn Fn(&Path, &[u8]) -> std::io::Result<()> + Send>;

fn atomic_writer() -> Writer {
    Box::new(|path, bytes| {
        use std::io::Write;
        crate::fsutil::write_atomically(path, |w| w.write_all(bytes))
    })
}

/// The annotations of one dataset.
pub struct Store {
    path: PathBuf,
    file: AnnotationFile,
    /// The bytes of the file when we last read or wrote it (None: there was none).
    seen: Option<Vec<u8>>,
    /// Inverse changes, newest last.
    undo: Vec<Change>,
    writer: Writer,
}

/// Where a dataset's annotations live: beside a folder, or for the embedded set in the user's
/// data folder (`$BEHAVE_DATA_DIR`, else `$XDG_DATA_HOME/behave`, else `~/.local/share/behave`).
pub fn path_for(dataset_dir: Option<&Path>) -> PathBuf {
    match dataset_dir {
        Some(d) => d.join(FILE_NAME),
        None => {
            let base = std::env::var_os("BEHAVE_DATA_DIR").map(PathBuf::from).unwrap_or_else(|| {
                std::env::var_os("XDG_DATA_HOME")
                    .map(|d| PathBuf::from(d).join("behave"))
                    .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".local/share/behave")))
                    .unwrap_or_else(std::env::temp_dir)
            });
            base.join("embedded-annotations.json")
        }
    }
}

fn read(path: &Path) -> Result<(AnnotationFile, Option<Vec<u8>>), AnnotateError> {
    let bytes = match std::fs::read(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((AnnotationFile::default(), None)),
        Err(e) => return Err(AnnotateError::Unreadable { path: path.into(), message: e.to_string() }),
        Ok(b) => b,
    };
    // The version first, so that a newer file is named as such even if its shape changed.
    #[derive(Deserialize)]
    struct Version {
        schema_version: u32,
    }
    let v: Version = serde_json::from_slice(&bytes).map_err(|e| AnnotateError::Unreadable { path: path.into(), message: e.to_string() })?;
    if v.schema_version > SCHEMA_VERSION {
        return Err(AnnotateError::NewerSchema { path: path.into(), found: v.schema_version });
    }
    let file: AnnotationFile =
        serde_json::from_slice(&bytes).map_err(|e| AnnotateError::Unreadable { path: path.into(), message: e.to_string() })?;
    Ok((file, Some(bytes)))
}

pub fn now_unix() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0)
}

/// `YYYY-MM-DDThh:mm:ssZ` of a Unix time (UTC).
pub fn utc_text(unix: u64) -> String {
    let days = (unix / 86_400) as i64;
    let secs = unix % 86_400;
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z", secs / 3600, secs / 60 % 60, secs % 60)
}

fn fresh_id(taken: &[Annotation]) -> u64 {
    use std::hash::{BuildHasher, Hasher};
    loop {
        let mut h = std::collections::hash_map::RandomState::new().build_hasher();
        h.write_u64(now_unix());
        h.write_u32(std::process::id());
        let id = h.finish() >> 11; // fits a JSON number exactly (53 bits)
        if id != 0 && !taken.iter().any(|a| a.id == id) {
            return id;
        }
    }
}

/// An exclusive lock on `.<file>.lock` beside the annotations, held while one change is read,
/// merged and written. (Not on the file itself: every save replaces it by a rename, and a lock
/// on the old file would not exclude a writer that opened the new one.)
struct SaveLock {
    _held: std::fs::File,
}

impl SaveLock {
    /// How long a save waits for another window's save before it gives up.
    const PATIENCE: std::time::Duration = std::time::Duration::from_secs(10);

    fn take(path: &Path) -> std::io::Result<SaveLock> {
        use std::os::fd::AsRawFd;
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let lock_path = path.with_file_name(format!(".{name}.lock"));
        let file = std::fs::OpenOptions::new().create(true).truncate(false).write(true).open(&lock_path)?;
        let started = std::time::Instant::now();
        loop {
            // SAFETY: flock on a descriptor this function owns; no memory is passed.
            if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } == 0 {
                // Released when the file is closed (dropped).
                return Ok(SaveLock { _held: file });
            }
            let e = std::io::Error::last_os_error();
            if e.raw_os_error() != Some(libc::EWOULDBLOCK) {
                return Err(e);
            }
            if started.elapsed() > Self::PATIENCE {
                return Err(std::io::Error::other(format!(
                    "another window has been saving for {} s ({} is locked)",
                    Self::PATIENCE.as_secs(),
                    lock_path.display()
                )));
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
    }
}

impl Store {
    /// Opens (or starts) the annotations at `path`. Refuses a file it cannot read or that a
    /// newer version wrote, without touching it.
    pub fn open(path: &Path) -> Result<Store, AnnotateError> {
        let (file, seen) = read(path)?;
        Ok(Store { path: path.to_path_buf(), file, seen, undo: Vec::new(), writer: atomic_writer() })
    }

    /// The same with another way of writing (tests: a writer that fails part way).
    pub fn with_writer(mut self, writer: Writer) -> Store {
        self.writer = writer;
        self
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn tags(&self) -> &[String] {
        &self.file.tags
    }

    pub fn all(&self) -> &[Annotation] {
        &self.file.annotations
    }

    pub fn for_sample<'a>(&'a self, sample: &'a str) -> impl Iterator<Item = &'a Annotation> + 'a {
        self.file.annotations.iter().filter(move |a| a.sample == sample)
    }

    pub fn get(&self, id: u64) -> Option<&Annotation> {
        self.file.annotations.iter().find(|a| a.id == id)
    }

    pub fn can_undo(&self) -> bool {
        !self.undo.is_empty()
    }

    /// Whether the file on disk differs from what this store last read or wrote (another
    /// window or a script changed it).
    pub fn changed_on_disk(&self) -> bool {
        std::fs::read(&self.path).ok() != self.seen
    }

    /// Reads the file again (after [`Self::changed_on_disk`]).
    pub fn reload(&mut self) -> Result<(), AnnotateError> {
        let (file, seen) = read(&self.path)?;
        self.file = file;
        self.seen = seen;
        Ok(())
    }

    /// Applies `change` to the file as it is now on disk and writes it, holding the file's
    /// lock from the read to the rename, so that another window's save in between cannot be
    /// overwritten. On any error nothing changes, in memory or on disk.
    fn apply(&mut self, change: Change) -> Result<(), AnnotateError> {
        let write_err = |e: std::io::Error| AnnotateError::Write { path: self.path.clone(), message: e.to_string() };
        if let Some(dir) = self.path.parent() {
            std::fs::create_dir_all(dir).map_err(write_err)?;
        }
        let _lock = SaveLock::take(&self.path).map_err(write_err)?;
        let mut file = if self.changed_on_disk() { read(&self.path)?.0 } else { self.file.clone() };
        match &change {
            Change::Put(a) => match file.annotations.iter_mut().find(|x| x.id == a.id) {
                Some(x) => *x = a.clone(),
                None => file.annotations.push(a.clone()),
            },
            Change::Delete(id) => file.annotations.retain(|x| x.id != *id),
            Change::PutMany(all) => {
                for a in all {
                    match file.annotations.iter_mut().find(|x| x.id == a.id) {
                        Some(x) => *x = a.clone(),
                        None => file.annotations.push(a.clone()),
                    }
                }
            }
            Change::DeleteMany(ids) => file.annotations.retain(|x| !ids.contains(&x.id)),
        }
        file.annotations.sort_by(|a, b| a.sample.cmp(&b.sample).then(a.start_frame.cmp(&b.start_frame)).then(a.id.cmp(&b.id)));
        let mut bytes = serde_json::to_vec_pretty(&file).map_err(|e| AnnotateError::Invalid(e.to_string()))?;
        bytes.push(b'\n');
        (self.writer)(&self.path, &bytes).map_err(|e| AnnotateError::Write { path: self.path.clone(), message: e.to_string() })?;
        self.file = file;
        self.seen = Some(bytes);
        Ok(())
    }

    fn check(&self, a: &Annotation) -> Result<(), AnnotateError> {
        if a.end_frame < a.start_frame {
            return Err(AnnotateError::Invalid(format!("range {}..{} ends before it starts", a.start_frame, a.end_frame)));
        }
        if a.sample.trim().is_empty() || a.tag.trim().is_empty() {
            return Err(AnnotateError::Invalid("an annotation needs a sample and a tag".into()));
        }
        Ok(())
    }

    /// Adds an annotation (its id, times are set here) and saves; returns its id.
    pub fn add(
        &mut self,
        sample: &str,
        range: (usize, usize),
        tag: &str,
        note: &str,
        checkpoint: Option<String>,
    ) -> Result<u64, AnnotateError> {
        let now = now_unix();
        let a =
            Annotation { note: note.to_string(), checkpoint, ..Annotation::new(fresh_id(&self.file.annotations), sample, range, tag, now) };
        self.check(&a)?;
        let id = a.id;
        self.apply(Change::Put(a))?;
        self.undo.push(Change::Delete(id));
        Ok(id)
    }

    /// Adds the suggestions not made already for `checkpoint` (any annotation of the same
    /// sample and rule with that checkpoint and an overlapping range: proposed, accepted or
    /// rejected), in one save and one undo step. Returns how many were added and left out.
    pub fn add_suggestions(&mut self, found: &[crate::suggest::Suggestion], checkpoint: &str) -> Result<(usize, usize), AnnotateError> {
        let now = now_unix();
        let mut new: Vec<Annotation> = Vec::new();
        let mut skipped = 0;
        for s in found {
            let known = self.file.annotations.iter().chain(new.iter()).any(|a| {
                a.sample == s.sample
                    && a.suggestion.as_deref() == Some(s.kind.name())
                    && a.checkpoint.as_deref() == Some(checkpoint)
                    && a.start_frame <= s.end_frame
                    && s.start_frame <= a.end_frame
            });
            if known {
                skipped += 1;
                continue;
            }
            let mut taken: Vec<Annotation> = self.file.annotations.clone();
            taken.extend(new.iter().cloned());
            let a = Annotation {
                note: s.note.clone(),
                checkpoint: Some(checkpoint.to_string()),
                suggestion: Some(s.kind.name().to_string()),
                ..Annotation::new(fresh_id(&taken), &s.sample, (s.start_frame, s.end_frame), &s.kind.tag(), now)
            };
            self.check(&a)?;
            new.push(a);
        }
        if new.is_empty() {
            return Ok((0, skipped));
        }
        let ids: Vec<u64> = new.iter().map(|a| a.id).collect();
        let added = new.len();
        self.apply(Change::PutMany(new))?;
        self.undo.push(Change::DeleteMany(ids));
        Ok((added, skipped))
    }

    /// Accepts a suggestion: a normal annotation tagged `tag` (its rule's name when `None`).
    pub fn accept(&mut self, id: u64, tag: Option<&str>) -> Result<(), AnnotateError> {
        self.review(&[id], Some(tag))
    }

    /// Rejects a suggestion: kept as `rejected:<rule>`, so it is not proposed again.
    pub fn reject(&mut self, id: u64) -> Result<(), AnnotateError> {
        self.review(&[id], None)
    }

    /// Accepts (`Some(tag)`, the rule's name for `Some(None)`) or rejects (`None`) the
    /// suggestions `ids`, in one save and one undo step.
    pub fn review(&mut self, ids: &[u64], accept: Option<Option<&str>>) -> Result<(), AnnotateError> {
        let now = now_unix();
        let mut before = Vec::with_capacity(ids.len());
        let mut after = Vec::with_capacity(ids.len());
        for &id in ids {
            let a = self.get(id).cloned().ok_or(AnnotateError::NoSuchAnnotation(id))?;
            let rule = a.suggestion.clone().unwrap_or_else(|| a.tag.trim_start_matches(crate::suggest::SUGGESTED).to_string());
            let mut b = a.clone();
            b.tag = match accept {
                Some(tag) => tag.map(str::to_string).unwrap_or(rule),
                None => format!("{}{rule}", crate::suggest::REJECTED),
            };
            b.modified_unix = now;
            b.modified = utc_text(now);
            self.check(&b)?;
            before.push(a);
            after.push(b);
        }
        if after.is_empty() {
            return Ok(());
        }
        self.apply(Change::PutMany(after))?;
        self.undo.push(Change::PutMany(before));
        Ok(())
    }

    /// Changes an annotation through `edit` and saves.
    pub fn edit(&mut self, id: u64, edit: impl FnOnce(&mut Annotation)) -> Result<(), AnnotateError> {
        let before = self.get(id).cloned().ok_or(AnnotateError::NoSuchAnnotation(id))?;
        let mut a = before.clone();
        edit(&mut a);
        a.id = id;
        a.modified_unix = now_unix();
        a.modified = utc_text(a.modified_unix);
        self.check(&a)?;
        self.apply(Change::Put(a))?;
        self.undo.push(Change::Put(before));
        Ok(())
    }

    pub fn delete(&mut self, id: u64) -> Result<(), AnnotateError> {
        let before = self.get(id).cloned().ok_or(AnnotateError::NoSuchAnnotation(id))?;
        self.apply(Change::Delete(id))?;
        self.undo.push(Change::Put(before));
        Ok(())
    }

    /// Undoes this store's last change (saved like any change). Returns whether there was one.
    pub fn undo(&mut self) -> Result<bool, AnnotateError> {
        let Some(change) = self.undo.pop() else { return Ok(false) };
        if let Err(e) = self.apply(change.clone()) {
            self.undo.push(change);
            return Err(e);
        }
        Ok(true)
    }
}

/// A text cell of a CSV file: quoted, and never a formula. A spreadsheet runs a cell that
/// starts with `=`, `+`, `-`, `@`, a tab or a carriage return as a formula (OWASP's "CSV
/// injection"); a note is free text, so such a cell gets a leading `'`, which spreadsheets
/// show as text and do not evaluate.
pub fn csv_text(s: &str) -> String {
    let guard = if s.starts_with(['=', '+', '-', '@', '\t', '\r']) { "'" } else { "" };
    format!("\"{guard}{}\"", s.replace('"', "\"\""))
}

/// The annotations as CSV (one row each; text cells through [`csv_text`]).
pub fn write_csv(out: &mut dyn std::io::Write, all: &[Annotation]) -> std::io::Result<()> {
    writeln!(out, "id,sample,start_frame,end_frame,start_s,end_s,tag,note,checkpoint,modified")?;
    let q = csv_text;
    for a in all {
        writeln!(
            out,
            "{},{},{},{},{:.1},{:.1},{},{},{},{}",
            a.id,
            a.sample,
            a.start_frame,
            a.end_frame,
            a.start_frame as f64 / 10.0,
            a.end_frame as f64 / 10.0,
            q(&a.tag),
            q(&a.note),
            q(a.checkpoint.as_deref().unwrap_or("")),
            a.modified
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn store(dir: &Path) -> Store {
        Store::open(&dir.join(FILE_NAME)).unwrap()
    }

    #[test]
    fn every_change_is_saved_and_reads_back() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = store(dir.path());
        let a = s.add("P001A005S001", (10, 20), "too late", "hand came up after the user's", Some("full.ckpt".into())).unwrap();
        assert_eq!(store(dir.path()).all(), s.all(), "add saved");
        s.edit(a, |x| x.note = "edited".into()).unwrap();
        assert_eq!(store(dir.path()).get(a).unwrap().note, "edited", "edit saved");
        let b = s.add("P002A001S001", (0, 3), "jitter", "", None).unwrap();
        s.delete(a).unwrap();
        let back = store(dir.path());
        assert!(back.get(a).is_none() && back.get(b).is_some(), "delete saved");
        // Undo, newest first: the delete, then the edit.
        assert!(s.undo().unwrap());
        assert_eq!(store(dir.path()).get(a).unwrap().note, "edited");
        assert!(s.undo().unwrap()); // b's add
        assert!(store(dir.path()).get(b).is_none());
        assert!(s.undo().unwrap()); // the edit
        assert_eq!(store(dir.path()).get(a).unwrap().note, "hand came up after the user's");
        assert!(s.undo().unwrap()); // a's add
        assert!(store(dir.path()).all().is_empty());
        assert!(!s.undo().unwrap());
    }

    #[test]
    fn a_failing_write_leaves_the_previous_file_and_the_store_as_they_were() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(FILE_NAME);
        let mut s = store(dir.path());
        s.add("P001A005S001", (1, 2), "jitter", "", None).unwrap();
        let before = std::fs::read(&path).unwrap();
        // A writer that dies after writing half of the temporary file.
        let mut s = Store::open(&path).unwrap().with_writer(Box::new(|path, bytes| {
            crate::fsutil::write_atomically(path, |w| {
                use std::io::Write;
                w.write_all(&bytes[..bytes.len() / 2])?;
                Err(std::io::Error::other("killed mid-write"))
            })
        }));
        let err = s.add("P001A005S001", (5, 9), "other", "", None).unwrap_err();
        assert!(err.to_string().contains("previous file is intact"), "{err}");
        assert_eq!(std::fs::read(&path).unwrap(), before);
        assert_eq!(s.all().len(), 1);
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(left.len(), 2, "the file and its lock, no temporary file: {left:?}");
    }

    #[test]
    fn unreadable_and_newer_files_are_refused_untouched() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(FILE_NAME);
        std::fs::write(&path, b"{ broken").unwrap();
        assert!(matches!(Store::open(&path), Err(AnnotateError::Unreadable { .. })));
        let newer = br#"{"schema_version": 9, "whatever": []}"#;
        std::fs::write(&path, newer).unwrap();
        let err = Store::open(&path).err().unwrap();
        assert!(matches!(err, AnnotateError::NewerSchema { found: 9, .. }), "{err}");
        assert_eq!(std::fs::read(&path).unwrap(), newer);
    }

    #[test]
    fn two_windows_keep_each_others_edits() {
        let dir = tempfile::tempdir().unwrap();
        let mut one = store(dir.path());
        let mut two = store(dir.path());
        let a = one.add("P001A005S001", (1, 5), "too early", "", None).unwrap();
        assert!(two.changed_on_disk());
        let b = two.add("P002A005S001", (3, 4), "jitter", "", None).unwrap();
        let c = one.add("P003A005S001", (0, 9), "other", "", None).unwrap();
        two.delete(a).unwrap();
        one.edit(c, |x| x.note = "seen twice".into()).unwrap();
        let disk = store(dir.path());
        assert!(disk.get(a).is_none(), "two's delete survives one's later edit");
        assert!(disk.get(b).is_some());
        assert_eq!(disk.get(c).unwrap().note, "seen twice");
        assert!(two.changed_on_disk());
        two.reload().unwrap();
        assert_eq!(two.all(), disk.all());
    }

    /// Windows (here threads, each with its own store and its own lock descriptor) saving at
    /// the same moment: every addition survives.
    #[test]
    fn saves_at_the_same_moment_lose_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(FILE_NAME);
        let (windows, each) = (4, 25);
        std::thread::scope(|scope| {
            for w in 0..windows {
                let path = &path;
                scope.spawn(move || {
                    let mut s = Store::open(path).unwrap();
                    for k in 0..each {
                        s.add(&format!("P{:03}A005S001", w + 1), (k, k + 1), "jitter", &format!("window {w} note {k}"), None).unwrap();
                    }
                });
            }
        });
        assert_eq!(Store::open(&path).unwrap().all().len(), windows * each);
    }

    #[test]
    fn csv_cells_are_never_formulas() {
        for bad in ["=HYPERLINK(\"x\")", "+1", "-2+3", "@SUM(A1)", "\tx", "\rx"] {
            let cell = csv_text(bad);
            assert!(cell.starts_with("\"'"), "{bad:?} -> {cell}");
        }
        assert_eq!(csv_text("fine, \"quoted\""), "\"fine, \"\"quoted\"\"\"");
        let a = Annotation { note: "=cmd|' /C calc'!A0".into(), ..Annotation::new(1, "P001A005S001", (0, 1), "other", 0) };
        let mut out = Vec::new();
        write_csv(&mut out, &[a]).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert!(text.lines().nth(1).unwrap().contains(",\"'=cmd|' /C calc'!A0\","), "{text}");
    }

    #[test]
    fn bad_annotations_are_refused_and_times_print_as_utc() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = store(dir.path());
        assert!(s.add("P001A005S001", (9, 3), "jitter", "", None).is_err());
        assert!(s.add("", (1, 3), "jitter", "", None).is_err());
        assert!(!dir.path().join(FILE_NAME).exists(), "nothing written");
        assert_eq!(utc_text(0), "1970-01-01T00:00:00Z");
        assert_eq!(utc_text(1_781_308_800), "2026-06-13T00:00:00Z");
        assert_eq!(utc_text(951_782_400), "2000-02-29T00:00:00Z");
    }

    #[test]
    fn suggestions_are_added_once_accepted_rejected_and_undone() {
        use crate::suggest::{FailureKind, Suggestion};
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(FILE_NAME);
        let mut store = Store::open(&path).unwrap();
        let s = |sample: &str, kind, range: (usize, usize)| Suggestion {
            sample: sample.into(),
            kind,
            start_frame: range.0,
            end_frame: range.1,
            note: "measured".into(),
        };
        let found = [s("P001A001S001", FailureKind::StareForBow, (0, 40)), s("P002A005S001", FailureKind::HandsApart, (20, 26))];
        assert_eq!(store.add_suggestions(&found, "a.ckpt").unwrap(), (2, 0));
        assert!(store.all().iter().all(Annotation::is_suggested));
        // The same again: nothing new; for another checkpoint: all new.
        assert_eq!(store.add_suggestions(&found, "a.ckpt").unwrap(), (0, 2));
        let ids: Vec<u64> = store.all().iter().map(|a| a.id).collect();
        store.accept(ids[0], None).unwrap();
        store.reject(ids[1]).unwrap();
        let tags: Vec<&str> = store.all().iter().map(|a| a.tag.as_str()).collect();
        assert_eq!(tags, ["stare-for-bow", "rejected:hands-apart"]);
        // A rejected one is not proposed again for its checkpoint, even when its range moved a little.
        assert_eq!(store.add_suggestions(&[s("P002A005S001", FailureKind::HandsApart, (22, 28))], "a.ckpt").unwrap(), (0, 1));
        // Undo: the rejection, then the acceptance, then the whole batch at once.
        store.undo().unwrap();
        assert!(store.get(ids[1]).unwrap().is_suggested());
        store.undo().unwrap();
        assert!(store.get(ids[0]).unwrap().is_suggested());
        store.undo().unwrap();
        assert!(store.all().is_empty());
        // On disk as in memory; a file without the field (an older behave's) still reads.
        assert!(Store::open(&path).unwrap().all().is_empty());
        std::fs::write(&path, r#"{"schema_version":1,"tags":["other"],"annotations":[{"id":3,"sample":"P001A001S001","start_frame":0,"end_frame":1,"tag":"other","created_unix":0,"modified_unix":0}]}"#).unwrap();
        assert_eq!(Store::open(&path).unwrap().all()[0].suggestion, None);
    }
}
