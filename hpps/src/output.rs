//! Every file a command writes goes through here, so nothing a user has is lost:
//!
//! * [`OutputPlan`] checks all of a command's outputs before any slow work starts: an existing
//!   file is refused unless `--force`, a directory or a missing parent folder is refused, and an
//!   output that is one of the command's inputs, or another of its outputs, is refused (even
//!   with `--force`).
//! * [`write_atomic`] / [`AtomicFile`] write to a temporary file beside the target and rename it
//!   over the target only once everything was written and synced: a failed write (disk full, a
//!   frame that fails mid-run) leaves the previous file, or nothing, never a truncated file.
//! * [`OutputDir`] is a folder a command owns: it records every file it writes in a manifest, and
//!   a rerun removes only the files that manifest lists; a folder with other content is refused.
use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Component, Path, PathBuf};

fn io_err(path: &Path, kind: std::io::ErrorKind, msg: impl Into<String>) -> Error {
    Error::Io {
        path: path.to_path_buf(),
        source: std::io::Error::new(kind, msg.into()),
    }
}

fn io_at(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |source| Error::Io { path: path.to_path_buf(), source }
}

/// Fails unless `path` may be written: not a directory, its folder exists, and it does not
/// exist yet unless `force`.
pub fn check_new(path: &Path, force: bool) -> Result<()> {
    if path.as_os_str().is_empty() {
        return Err(io_err(path, std::io::ErrorKind::InvalidInput, "empty output path"));
    }
    if path.is_dir() {
        return Err(io_err(path, std::io::ErrorKind::IsADirectory, "is a directory; name a file to write"));
    }
    if path.exists() && !force {
        return Err(Error::Exists { path: path.to_path_buf() });
    }
    let parent = parent_of(path);
    if !parent.is_dir() {
        return Err(io_err(path, std::io::ErrorKind::NotFound, format!("folder {} does not exist", parent.display())));
    }
    Ok(())
}

fn parent_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// A key that is equal for two paths naming the same file: the device and inode when the file
/// exists (so hard links and symlinks match), else the canonical folder plus the file name.
#[derive(Clone, Debug, PartialEq, Eq)]
enum FileKey {
    #[cfg(unix)]
    Inode(u64, u64),
    Path(PathBuf),
}

fn file_key(path: &Path) -> FileKey {
    #[cfg(unix)]
    if let Ok(m) = std::fs::metadata(path) {
        use std::os::unix::fs::MetadataExt;
        return FileKey::Inode(m.dev(), m.ino());
    }
    if let Ok(c) = std::fs::canonicalize(path) {
        return FileKey::Path(c);
    }
    let parent = std::fs::canonicalize(parent_of(path)).unwrap_or_else(|_| parent_of(path).to_path_buf());
    FileKey::Path(parent.join(path.file_name().unwrap_or_default()))
}

/// True when `a` and `b` name the same file (existing or not).
pub fn same_file(a: &Path, b: &Path) -> bool {
    let (ka, kb) = (file_key(a), file_key(b));
    if ka == kb {
        return true;
    }
    // One exists and the other not: compare by path as well.
    let by_path = |p: &Path| match std::fs::canonicalize(p) {
        Ok(c) => c,
        Err(_) => std::fs::canonicalize(parent_of(p))
            .unwrap_or_else(|_| parent_of(p).to_path_buf())
            .join(p.file_name().unwrap_or_default()),
    };
    by_path(a) == by_path(b)
}

/// A command's inputs and outputs, checked together before the slow part of the command.
#[derive(Debug)]
pub struct OutputPlan {
    force: bool,
    inputs: Vec<(String, PathBuf)>,
    outputs: Vec<(String, PathBuf)>,
}

impl OutputPlan {
    /// `force`: existing output files may be replaced (inputs never are).
    pub fn new(force: bool) -> Self {
        OutputPlan { force, inputs: vec![], outputs: vec![] }
    }

    /// Declares a file the command reads; `what` names the option (e.g. `--weights`).
    pub fn input(mut self, what: &str, path: &Path) -> Self {
        self.inputs.push((what.to_string(), path.to_path_buf()));
        self
    }

    /// Declares a file the command will write; fails at once if it cannot be written or is an
    /// input or another output.
    pub fn output(mut self, what: &str, path: &Path) -> Result<Self> {
        for (w, p) in self.inputs.iter().chain(&self.outputs) {
            if same_file(p, path) {
                return Err(io_err(
                    path,
                    std::io::ErrorKind::InvalidInput,
                    format!("{what} is the same file as {w}; choose another path"),
                ));
            }
        }
        check_new(path, self.force)?;
        self.outputs.push((what.to_string(), path.to_path_buf()));
        Ok(self)
    }
}

/// Bytes to `path` atomically (see the module docs); refuses an existing file unless `force`.
pub fn write_bytes(path: &Path, bytes: &[u8], force: bool) -> Result<()> {
    write_atomic(path, force, |w| w.write_all(bytes))
}

/// Writes `path` atomically through `fill`; refuses an existing file unless `force`.
pub fn write_atomic(
    path: &Path,
    force: bool,
    fill: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<()> {
    let mut f = AtomicFile::create(path, force)?;
    fill(f.writer()).map_err(io_at(path))?;
    f.commit()
}

/// Writes a PNG atomically.
pub fn write_png<P, C>(img: &image::ImageBuffer<P, C>, path: &Path, force: bool) -> Result<()>
where
    P: image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
    C: std::ops::Deref<Target = [P::Subpixel]>,
{
    let mut f = AtomicFile::create(path, force)?;
    img.write_to(f.writer(), image::ImageFormat::Png)
        .map_err(|e| Error::Image { path: path.to_path_buf(), msg: e.to_string() })?;
    f.commit()
}

/// A file being written: bytes go to a temporary file beside the target; [`AtomicFile::commit`]
/// renames it over the target, and dropping it uncommitted removes the temporary file.
pub struct AtomicFile {
    target: PathBuf,
    tmp: PathBuf,
    file: Option<std::io::BufWriter<std::fs::File>>,
    force: bool,
}

impl AtomicFile {
    /// Starts writing `path`; refuses an existing file unless `force`.
    pub fn create(path: &Path, force: bool) -> Result<AtomicFile> {
        check_new(path, force)?;
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let dir = parent_of(path);
        let mut n = 0u32;
        loop {
            let tmp = dir.join(format!(".{name}.{}.{n}.tmp", std::process::id()));
            match std::fs::OpenOptions::new().write(true).create_new(true).open(&tmp) {
                Ok(file) => {
                    return Ok(AtomicFile {
                        target: path.to_path_buf(),
                        tmp,
                        file: Some(std::io::BufWriter::new(file)),
                        force,
                    })
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && n < 1000 => n += 1,
                Err(source) => return Err(Error::Io { path: path.to_path_buf(), source }),
            }
        }
    }

    /// The buffered writer of the temporary file.
    pub fn writer(&mut self) -> &mut std::io::BufWriter<std::fs::File> {
        self.file.as_mut().expect("present until commit")
    }

    /// Flushes, syncs and renames the temporary file over the target.
    pub fn commit(mut self) -> Result<()> {
        let file = self.file.take().expect("present until commit");
        let target = self.target.clone();
        let file = file.into_inner().map_err(|e| Error::Io { path: target.clone(), source: e.into_error() })?;
        file.sync_all().map_err(io_at(&target))?;
        drop(file);
        // A file that appeared since `create` is still protected without `force`.
        if !self.force && target.exists() {
            return Err(Error::Exists { path: target });
        }
        std::fs::rename(&self.tmp, &target).map_err(io_at(&target))?;
        Ok(())
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.writer().write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.writer().flush()
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.take().is_some() || self.tmp.exists() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Name of the manifest an [`OutputDir`] keeps in its folder.
pub const MANIFEST: &str = ".hpps-outputs";

/// A folder whose files a command writes and may later replace. The manifest lists every file
/// written (recorded before the file is written, so an interrupted run is covered too); a
/// rerun removes those files and only those.
pub struct OutputDir {
    root: PathBuf,
    owner: String,
    written: Vec<String>,
}

fn relative_ok(rel: &str) -> bool {
    let p = Path::new(rel);
    !rel.is_empty() && p.components().all(|c| matches!(c, Component::Normal(_)))
}

impl OutputDir {
    /// Checks, without changing anything, that `root` may take the files `planned` (relative
    /// paths): it is absent, empty, or holds a manifest by `owner`, and no planned file exists
    /// that the manifest does not list.
    pub fn check(root: &Path, owner: &str, planned: &[String]) -> Result<()> {
        Self::previous(root, owner, planned).map(|_| ())
    }

    /// Files of the previous run (from the manifest), after the checks of [`OutputDir::check`].
    fn previous(root: &Path, owner: &str, planned: &[String]) -> Result<Vec<String>> {
        if let Some(bad) = planned.iter().find(|r| !relative_ok(r)) {
            return Err(Error::invalid("output file", format!("`{bad}` is not a plain relative path")));
        }
        if !root.exists() {
            return Ok(vec![]);
        }
        if !root.is_dir() {
            return Err(io_err(root, std::io::ErrorKind::AlreadyExists, "exists and is not a folder"));
        }
        let manifest = root.join(MANIFEST);
        if !manifest.exists() {
            let empty = std::fs::read_dir(root).map_err(io_at(root))?.next().is_none();
            if empty {
                return Ok(vec![]);
            }
            return Err(io_err(
                root,
                std::io::ErrorKind::AlreadyExists,
                format!("folder is not empty and was not written by {owner} (no {MANIFEST}); choose another --out"),
            ));
        }
        let text = std::fs::read_to_string(&manifest).map_err(io_at(&manifest))?;
        let mut lines = text.lines();
        let head = lines.next().unwrap_or_default();
        if head != format!("# {owner}") {
            return Err(io_err(
                &manifest,
                std::io::ErrorKind::InvalidData,
                format!("not a manifest of {owner} (first line `{head}`); choose another --out"),
            ));
        }
        let listed: Vec<String> = lines.map(str::to_string).filter(|l| !l.is_empty()).collect();
        if let Some(bad) = listed.iter().find(|r| !relative_ok(r)) {
            return Err(io_err(
                &manifest,
                std::io::ErrorKind::InvalidData,
                format!("lists `{bad}`, not a plain relative path; refusing to clear the folder"),
            ));
        }
        for p in planned {
            let path = root.join(p);
            if path.symlink_metadata().is_ok() && !listed.contains(p) {
                return Err(io_err(
                    &path,
                    std::io::ErrorKind::AlreadyExists,
                    format!("exists and was not written by {owner}; refusing to overwrite it"),
                ));
            }
        }
        Ok(listed)
    }

    /// Takes `root` for a new run: checks it as [`OutputDir::check`] does, removes the files the
    /// previous manifest lists, and starts a new, empty manifest.
    pub fn prepare(root: &Path, owner: &str, planned: &[String]) -> Result<OutputDir> {
        let previous = Self::previous(root, owner, planned)?;
        for rel in &previous {
            let p = root.join(rel);
            match p.symlink_metadata() {
                Ok(m) if m.is_file() || m.file_type().is_symlink() => {
                    std::fs::remove_file(&p).map_err(io_at(&p))?;
                }
                _ => {}
            }
        }
        std::fs::create_dir_all(root).map_err(io_at(root))?;
        let dir = OutputDir {
            root: root.to_path_buf(),
            owner: owner.to_string(),
            written: vec![],
        };
        dir.save_manifest()?;
        Ok(dir)
    }

    /// The folder the files go in.
    pub fn root(&self) -> &Path {
        &self.root
    }

    fn save_manifest(&self) -> Result<()> {
        let mut text = format!("# {}\n", self.owner);
        for r in &self.written {
            text.push_str(r);
            text.push('\n');
        }
        write_bytes(&self.root.join(MANIFEST), text.as_bytes(), true)
    }

    /// Records `rel` in the manifest, creates its folder and returns its full path, to be
    /// written with `force` (the file is this command's own).
    pub fn file(&mut self, rel: &str) -> Result<PathBuf> {
        if !relative_ok(rel) {
            return Err(Error::invalid("output file", format!("`{rel}` is not a plain relative path")));
        }
        let path = self.root.join(rel);
        if !self.written.iter().any(|w| w == rel) {
            if path.symlink_metadata().is_ok() {
                return Err(io_err(
                    &path,
                    std::io::ErrorKind::AlreadyExists,
                    format!("exists and was not written by {}; refusing to overwrite it", self.owner),
                ));
            }
            self.written.push(rel.to_string());
            self.save_manifest()?;
        }
        let parent = parent_of(&path);
        std::fs::create_dir_all(parent).map_err(io_at(parent))?;
        Ok(path)
    }
}
