//! File helpers: reading with the path in the error, and writing a run's
//! outputs all or nothing.
//!
//! Every output goes first to a temporary file (next to a regular file, so
//! that the rename is atomic; in the system's temporary folder for a FIFO or
//! a device, which is then written straight, never replaced). A symlink is
//! followed: its target is written, the link stays. [`Outputs::commit`]
//! puts every file of the run in place; a run that fails first, or is
//! interrupted (SIGINT, SIGTERM), removes its temporaries and leaves no
//! output of the run behind.

use anyhow::{anyhow, bail, Context, Result};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// Largest text file read whole (a log is streamed instead): 1 GiB.
pub const MAX_READ_BYTES: u64 = 1 << 30;

/// Reads a UTF-8 text file (a leading byte-order mark is skipped; invalid
/// UTF-8 names its line).
pub fn read(path: &Path) -> Result<String> {
    let cannot = || format!("cannot read {}", path.display());
    let meta = std::fs::metadata(path).with_context(cannot)?;
    if meta.is_dir() {
        bail!("cannot read {}: it is a folder, not a file", path.display());
    }
    if meta.is_file() && meta.len() > MAX_READ_BYTES {
        bail!(
            "cannot read {}: {} bytes, more than the {MAX_READ_BYTES} this file may have",
            path.display(),
            meta.len()
        );
    }
    let bytes = std::fs::read(path).with_context(cannot)?;
    text(bytes).with_context(cannot)
}

/// UTF-8 text from bytes: a byte-order mark is skipped, invalid UTF-8 is an
/// error naming its line and column.
pub fn text(mut bytes: Vec<u8>) -> Result<String> {
    if bytes.starts_with(b"\xEF\xBB\xBF") {
        bytes.drain(..3);
    }
    String::from_utf8(bytes).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        let before = &e.as_bytes()[..at];
        let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
        let col = at - before.iter().rposition(|&b| b == b'\n').map_or(0, |p| p + 1) + 1;
        anyhow!("line {line}, byte {col}: not valid UTF-8 text")
    })
}

/// Reads a camera file (ROS camera_info or ORB-SLAM settings YAML; the
/// parser checks the intrinsics), naming the file in errors.
pub fn camera_file(path: &Path) -> Result<deixis_core::camera::CameraFile> {
    deixis_core::camera::Camera::from_yaml_str(&read(path)?).with_context(|| format!("{}", path.display()))
}

/// Comma-separated class indices (`0,4`) of an option named `what`.
pub fn classes<T: std::str::FromStr>(s: &str, what: &str) -> Result<Vec<T>>
where
    T::Err: std::error::Error + Send + Sync + 'static,
{
    s.split(',')
        .map(|c| {
            c.trim()
                .parse()
                .with_context(|| format!("{what}: `{c}` is not a class index"))
        })
        .collect()
}

/// Checks a whole-number flag against its bounds.
pub fn in_range(flag: &str, v: usize, lo: usize, hi: usize) -> Result<()> {
    if !(lo..=hi).contains(&v) {
        bail!("{flag} {v}: must be {lo} to {hi}");
    }
    Ok(())
}

/// The help of `--pose-tiles`, as `pose`, `perceive` and `live` take it.
pub const POSE_TILES_HELP: &str = "How far down BlazePose looks for people far away when the whole frame shows nobody: 0 not at all, 1 in half squares, 2 down to quarter squares, 3 down to eighths (people 20-25 m away, 45-60 px tall; the default). Each level costs more on a frame with nobody in it";

/// `--pose-tiles N` into the pose options: 0 no tiled look, N > 0 down to
/// the Nth of [`deixis_vision::blazepose::TILE_SIDES`].
pub fn pose_tiles(n: usize, options: &mut deixis_vision::blazepose::PoseOptions) -> Result<()> {
    in_range("--pose-tiles", n, 0, deixis_vision::blazepose::TILE_SIDES.len())?;
    options.tiles = n > 0;
    options.tile_levels = n;
    Ok(())
}

/// Checks a real-valued flag against its bounds (NaN and infinities out).
pub fn in_range_f64(flag: &str, v: f64, lo: f64, hi: f64) -> Result<()> {
    if !(v.is_finite() && (lo..=hi).contains(&v)) {
        bail!("{flag} {v}: must be a number from {lo} to {hi}");
    }
    Ok(())
}

/// The frame rates accepted by `--fps`, frames a second.
pub const FPS_RANGE: (f64, f64) = (0.1, 1000.0);

/// Checks `--fps` when given.
pub fn check_fps(fps: Option<f64>) -> Result<()> {
    match fps {
        Some(f) => in_range_f64("--fps", f, FPS_RANGE.0, FPS_RANGE.1),
        None => Ok(()),
    }
}

/// Whether the pose stage tracks a person from frame to frame: in a video,
/// and in a folder given a frame rate (a clip of one camera, as `simulate
/// --pixels --write-frames` leaves), unless `--no-tracking`. A folder
/// without `--fps` is still photos, each detected afresh. Tracking is what
/// `simulate --pixels` runs, so `perceive` on one of its clip folders with
/// `--fps` gives the run's log.
pub fn pose_tracking(input: &std::path::Path, fps: Option<f64>, no_tracking: bool) -> bool {
    (deixis_vision::media::is_video(input) || fps.is_some()) && !no_tracking
}

/// `--wrists blazepose|movenet`: whether MoveNet's wrists replace
/// BlazePose's after the refiner (README, "A second network for the
/// wrists"). MoveNet goes with the refiner, and its converted model must load
/// from `models`: both are refused here, before any frame is read.
pub fn movenet_wrists(wrists: &str, refiner: bool, models: &std::path::Path) -> Result<bool> {
    match wrists {
        "blazepose" => Ok(false),
        "movenet" => {
            if !refiner {
                anyhow::bail!("--wrists movenet goes with the refiner (--refiner builtin or a file)");
            }
            deixis_vision::movenet::MoveNet::load(models).map_err(|e| anyhow::anyhow!("--wrists movenet: {e}"))?;
            Ok(true)
        }
        other => anyhow::bail!("unknown --wrists `{other}` (blazepose, movenet)"),
    }
}

/// `--tiles`: from 1 (the whole image only) to the detector's most.
pub fn check_tiles(n: u32) -> Result<()> {
    let max = deixis_vision::windows::MAX_TILES;
    if !(1..=max).contains(&n) {
        anyhow::bail!("--tiles {n}: from 1 (the whole image only) to {max}");
    }
    Ok(())
}

/// An observation log as text, checked against our own reader first: a
/// writer must not emit what the readers refuse (a `null` time, a NaN).
pub fn log_text(log: &deixis_core::log::Log) -> Result<String> {
    let text = deixis_core::log::write_log(log);
    deixis_core::log::read_log(&text).context("the log to be written does not read back; nothing was written")?;
    Ok(text)
}

/// A TUM trajectory as text, checked against our own reader first.
pub fn tum_text(poses: &[deixis_slam::trajectory::Pose]) -> Result<String> {
    let text = deixis_slam::trajectory::write_tum(poses);
    deixis_slam::trajectory::parse_tum(&text, "the trajectory to be written")
        .context("the trajectory does not read back; nothing was written")?;
    Ok(text)
}

/// What the process has in flight, removed on SIGINT/SIGTERM: temporary
/// files, folders made by runs not yet committed (removed when empty), and
/// whole temporary folders (removed with their contents).
#[derive(Default)]
struct Pending {
    files: Vec<PathBuf>,
    dirs: Vec<PathBuf>,
    trees: Vec<PathBuf>,
}

static PENDING: Mutex<Pending> = Mutex::new(Pending {
    files: Vec::new(),
    dirs: Vec::new(),
    trees: Vec::new(),
});

fn pending() -> std::sync::MutexGuard<'static, Pending> {
    PENDING.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn forget(tmp: &Path) {
    pending().files.retain(|t| t != tmp);
}

/// The folder `p` is in (`.` for a bare name).
fn parent_of(p: &Path) -> &Path {
    p.parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// The folder `p` is in, which must exist; `shown` names the output in the
/// error.
fn existing_parent<'a>(p: &'a Path, shown: &Path) -> Result<&'a Path> {
    let dir = parent_of(p);
    if !dir.is_dir() {
        bail!(
            "cannot write {}: the folder {} does not exist",
            shown.display(),
            dir.display()
        );
    }
    Ok(dir)
}

/// Removes every temporary file of the process, then the folders made for
/// outputs not yet committed (the signal handler's work).
pub fn remove_temps() {
    let mut p = pending();
    for t in p.files.drain(..) {
        let _ = std::fs::remove_file(t);
    }
    for t in p.trees.drain(..) {
        let _ = std::fs::remove_dir_all(t);
    }
    for d in p.dirs.drain(..).rev() {
        let _ = std::fs::remove_dir(d);
    }
}

/// Set by a command that ends by itself on SIGINT/SIGTERM (`deixis live`):
/// the first signal then only sets [`STOP`].
pub static GRACEFUL: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
/// A graceful command's signal to end: finish, commit its outputs, exit.
pub static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Installs the SIGINT/SIGTERM handler: temporaries removed, exit 130 (for
/// a [`GRACEFUL`] command, the first signal sets [`STOP`] and the second
/// does that).
pub fn on_interrupt_clean_up() {
    use std::sync::atomic::Ordering;
    let _ = ctrlc::set_handler(|| {
        if GRACEFUL.load(Ordering::SeqCst) && !STOP.swap(true, Ordering::SeqCst) {
            eprintln!("deixis: stopping at the next frame (again to abort: nothing of this run is then written)");
            return;
        }
        remove_temps();
        eprintln!("deixis: interrupted; nothing of this run was written");
        std::process::exit(130);
    });
}

/// Where an output goes.
#[derive(Debug, Clone, PartialEq)]
enum Target {
    /// A regular file or a new path: temporary file, then rename.
    Replace(PathBuf),
    /// A FIFO, a character or block device or a socket: written straight.
    Direct(PathBuf),
}

/// Where writing `path` goes: symlinks followed (at most 40), a folder
/// refused, a missing parent folder named.
fn target(path: &Path) -> Result<Target> {
    let mut p = path.to_path_buf();
    for _ in 0..40 {
        match std::fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => {
                let to = std::fs::read_link(&p).with_context(|| format!("cannot read the link {}", p.display()))?;
                p = match p.parent() {
                    Some(dir) if to.is_relative() => dir.join(to),
                    _ => to,
                };
            }
            Ok(m) if m.is_dir() => bail!("cannot write {}: it is a folder", path.display()),
            Ok(m) if m.is_file() => return Ok(Target::Replace(p)),
            Ok(_) => return Ok(Target::Direct(p)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                existing_parent(&p, path)?;
                return Ok(Target::Replace(p));
            }
            Err(e) => return Err(e).with_context(|| format!("cannot write {}", path.display())),
        }
    }
    bail!("cannot write {}: too many levels of symbolic links", path.display())
}

struct Staged {
    tmp: PathBuf,
    target: Target,
    shown: PathBuf,
}

/// The outputs of one run, all or nothing.
#[derive(Default)]
pub struct Outputs {
    staged: Vec<Staged>,
    /// New folders filled whole: (temporary folder, final path).
    trees: Vec<(PathBuf, PathBuf)>,
    seq: usize,
    /// Folders this run created, outermost first: removed again (when
    /// empty) if the run does not commit.
    created: Vec<PathBuf>,
    committed: bool,
}

impl Outputs {
    /// No outputs yet.
    pub fn new() -> Outputs {
        Outputs::default()
    }

    /// Creates folder `dir` (and its missing parents) for outputs of the run.
    pub fn folder(&mut self, dir: &Path) -> Result<()> {
        let mut missing = Vec::new();
        let mut d = Some(dir);
        while let Some(p) = d.filter(|p| !p.as_os_str().is_empty() && !p.exists()) {
            missing.push(p.to_path_buf());
            d = p.parent();
        }
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create the folder {}", dir.display()))?;
        let missing: Vec<PathBuf> = missing.into_iter().rev().collect();
        pending().dirs.extend(missing.iter().cloned());
        self.created.extend(missing);
        Ok(())
    }

    /// Reserves a new folder `dir` to be filled whole (by a library that
    /// writes many files): returns a temporary folder beside it, renamed to
    /// `dir` by the commit. `dir` must not exist yet.
    pub fn new_folder(&mut self, dir: &Path) -> Result<PathBuf> {
        if dir.exists() {
            bail!("{} exists already; name a new folder", dir.display());
        }
        let parent = existing_parent(dir, dir)?;
        let name = dir
            .file_name()
            .map_or_else(|| "out".into(), |n| n.to_string_lossy().to_string());
        let tmp = parent.join(format!(".{name}.tmp-{}-{}", std::process::id(), self.seq));
        self.seq += 1;
        std::fs::create_dir(&tmp).with_context(|| format!("cannot create the folder {}", tmp.display()))?;
        pending().trees.push(tmp.clone());
        self.trees.push((tmp.clone(), dir.to_path_buf()));
        Ok(tmp)
    }

    /// Stages `path` by letting `write` fill a temporary file (with the
    /// same extension, for writers that choose the format by it).
    pub fn stage(&mut self, path: &Path, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
        self.stage_as(path, None, write)
    }

    /// As [`Outputs::stage`], the temporary file named with extension `ext`
    /// whatever `path` ends with (a PNG written into a FIFO named `pipe`).
    pub fn stage_as(&mut self, path: &Path, ext: Option<&str>, write: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
        let t = target(path)?;
        let real = match &t {
            Target::Replace(p) | Target::Direct(p) => p.clone(),
        };
        let name = real
            .file_name()
            .map_or_else(|| "out".into(), |n| n.to_string_lossy().to_string());
        let ext = match ext {
            Some(e) => format!(".{e}"),
            None => real
                .extension()
                .map(|e| format!(".{}", e.to_string_lossy()))
                .unwrap_or_default(),
        };
        let tmp_name = format!(".{name}.tmp-{}-{}{ext}", std::process::id(), self.seq);
        self.seq += 1;
        let dir = match &t {
            Target::Replace(p) => parent_of(p).to_path_buf(),
            Target::Direct(_) => std::env::temp_dir(),
        };
        let tmp = dir.join(tmp_name);
        pending().files.push(tmp.clone());
        if let Err(e) = write(&tmp) {
            let _ = std::fs::remove_file(&tmp);
            forget(&tmp);
            return Err(e).with_context(|| format!("cannot write {}", path.display()));
        }
        self.staged.push(Staged {
            tmp,
            target: t,
            shown: path.to_path_buf(),
        });
        Ok(())
    }

    /// Reserves `path` for a writer that fills it over time (a video):
    /// returns the temporary path to write, put in place by the commit.
    pub fn reserve(&mut self, path: &Path) -> Result<PathBuf> {
        let mut at = None;
        self.stage(path, |tmp| {
            at = Some(tmp.to_path_buf());
            Ok(())
        })?;
        at.context("no temporary path")
    }

    /// Stages bytes for `path`.
    pub fn bytes(&mut self, path: &Path, data: &[u8]) -> Result<()> {
        self.stage(path, |tmp| std::fs::write(tmp, data).map_err(Into::into))
    }

    /// Stages text for `path`.
    pub fn text(&mut self, path: &Path, text: &str) -> Result<()> {
        self.bytes(path, text.as_bytes())
    }

    /// Puts every staged file in place. If one fails, those already put in
    /// place by this call are removed again and the error says which paths
    /// were not written.
    pub fn commit(mut self) -> Result<()> {
        let staged = std::mem::take(&mut self.staged);
        self.committed = true;
        let mut done: Vec<PathBuf> = Vec::new();
        let mut failed: Option<anyhow::Error> = None;
        let mut left: Vec<PathBuf> = Vec::new();
        for s in staged {
            if failed.is_some() {
                let _ = std::fs::remove_file(&s.tmp);
                forget(&s.tmp);
                left.push(s.shown);
                continue;
            }
            let r = match &s.target {
                Target::Replace(p) => std::fs::rename(&s.tmp, p).map(|()| Some(p.clone())),
                Target::Direct(p) => copy_into(&s.tmp, p).map(|()| None),
            };
            let _ = std::fs::remove_file(&s.tmp);
            forget(&s.tmp);
            match r {
                Ok(Some(p)) => done.push(p),
                Ok(None) => {}
                Err(e) => {
                    failed = Some(anyhow::Error::from(e).context(format!("cannot write {}", s.shown.display())));
                    left.push(s.shown);
                }
            }
        }
        for (tmp, dir) in std::mem::take(&mut self.trees) {
            pending().trees.retain(|t| *t != tmp);
            if failed.is_some() {
                let _ = std::fs::remove_dir_all(&tmp);
                left.push(dir);
                continue;
            }
            match std::fs::rename(&tmp, &dir) {
                Ok(()) => done.push(dir),
                Err(e) => {
                    let _ = std::fs::remove_dir_all(&tmp);
                    failed = Some(anyhow::Error::from(e).context(format!("cannot write {}", dir.display())));
                    left.push(dir);
                }
            }
        }
        if let Some(e) = failed {
            for p in &done {
                if p.is_dir() {
                    let _ = std::fs::remove_dir_all(p);
                    continue;
                }
                let _ = std::fs::remove_file(p);
            }
            self.committed = false;
            left.extend(done);
            let names: Vec<String> = left.iter().map(|p| p.display().to_string()).collect();
            return Err(e.context(format!("not written: {}", names.join(", "))));
        }
        Ok(())
    }
}

impl Drop for Outputs {
    fn drop(&mut self) {
        for s in self.staged.drain(..) {
            let _ = std::fs::remove_file(&s.tmp);
            forget(&s.tmp);
        }
        for (tmp, _) in self.trees.drain(..) {
            pending().trees.retain(|t| *t != tmp);
            let _ = std::fs::remove_dir_all(&tmp);
        }
        pending().dirs.retain(|d| !self.created.contains(d));
        if !self.committed {
            for d in self.created.iter().rev() {
                let _ = std::fs::remove_dir(d);
            }
        }
    }
}

/// Copies a temporary file into a FIFO or device, opened for writing only
/// (never created, never truncated, never replaced).
fn copy_into(tmp: &Path, to: &Path) -> std::io::Result<()> {
    let mut from = std::fs::File::open(tmp)?;
    let mut dst = std::fs::OpenOptions::new().write(true).open(to)?;
    std::io::copy(&mut from, &mut dst)?;
    Ok(())
}

/// Writes `text` to `path` as a run of one output.
pub fn write_atomic(path: &Path, text: &str) -> Result<()> {
    let mut o = Outputs::new();
    o.text(path, text)?;
    o.commit()
}

/// Writes to standard output; an error (a closed pipe) is returned, not a
/// panic as `print!` would make it.
pub fn out(text: &str) -> Result<()> {
    use std::io::Write;
    let mut o = std::io::stdout().lock();
    o.write_all(text.as_bytes())
        .context("cannot write to standard output")?;
    o.flush().context("cannot write to standard output")
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn pose_tiles_set_how_deep_the_far_look_goes() {
        use deixis_vision::blazepose::PoseOptions;
        let mut o = PoseOptions::default();
        pose_tiles(0, &mut o).unwrap();
        assert!(!o.tiles, "0 turns the tiled look off");
        for n in 1..=3 {
            pose_tiles(n, &mut o).unwrap();
            assert!(o.tiles);
            assert_eq!(o.tile_levels, n);
        }
        // The flag's default is the library's.
        assert_eq!(o, PoseOptions::default());
        let before = o;
        assert!(pose_tiles(4, &mut o).is_err());
        assert_eq!(o, before, "a refused value changes nothing");
    }

    #[test]
    fn a_symlink_is_followed_and_stays_a_link() {
        let d = tempfile::tempdir().unwrap();
        let real = d.path().join("real.txt");
        std::fs::write(&real, "old").unwrap();
        let link = d.path().join("link.txt");
        std::os::unix::fs::symlink("real.txt", &link).unwrap();
        write_atomic(&link, "new").unwrap();
        assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
        assert_eq!(std::fs::read_to_string(&real).unwrap(), "new");
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 2);
    }

    #[test]
    fn a_failed_run_leaves_nothing_and_a_folder_is_refused() {
        let d = tempfile::tempdir().unwrap();
        let mut o = Outputs::new();
        o.text(&d.path().join("a.txt"), "a").unwrap();
        let e = o.text(d.path(), "b").unwrap_err();
        assert!(format!("{e:#}").contains("it is a folder"), "{e:#}");
        drop(o);
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 0);
        let e = write_atomic(&d.path().join("no/such/x.txt"), "x").unwrap_err();
        assert!(format!("{e:#}").contains("does not exist"), "{e:#}");
    }

    #[test]
    fn folders_made_for_a_failed_run_are_removed() {
        let d = tempfile::tempdir().unwrap();
        let deep = d.path().join("a/b");
        let mut o = Outputs::new();
        o.folder(&deep).unwrap();
        o.text(&deep.join("x.txt"), "x").unwrap();
        drop(o);
        assert!(!d.path().join("a").exists());
        let mut o = Outputs::new();
        o.folder(&deep).unwrap();
        o.text(&deep.join("x.txt"), "x").unwrap();
        o.commit().unwrap();
        assert_eq!(std::fs::read_to_string(deep.join("x.txt")).unwrap(), "x");
    }

    #[test]
    fn a_fifo_is_written_straight_and_stays_a_fifo() {
        use std::os::unix::fs::FileTypeExt;
        let d = tempfile::tempdir().unwrap();
        let fifo = d.path().join("pipe");
        assert!(std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success());
        let reader = {
            let fifo = fifo.clone();
            std::thread::spawn(move || std::fs::read_to_string(fifo).unwrap())
        };
        write_atomic(&fifo, "through the pipe").unwrap();
        assert_eq!(reader.join().unwrap(), "through the pipe");
        assert!(std::fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo());
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 1);
    }

    #[test]
    fn writers_refuse_what_the_readers_refuse() {
        use deixis_core::log::{Frame, Header, Log};
        let mut log = Log {
            header: Header {
                camera: deixis_core::camera::Camera::BEBOP2,
                calibration: None,
                keypoints: None,
                meta: None,
            },
            frames: vec![Frame {
                t: 0.5,
                ..Frame::default()
            }],
        };
        assert!(log_text(&log).is_ok());
        log.frames[0].t = f64::NAN;
        let e = log_text(&log).unwrap_err();
        assert!(format!("{e:#}").contains("does not read back"), "{e:#}");
        let pose = deixis_slam::trajectory::Pose {
            t: f64::INFINITY,
            position: [0.0; 3],
            rotation: [0.0, 0.0, 0.0, 1.0],
        };
        assert!(tum_text(&[pose]).is_err());
    }

    #[test]
    fn text_skips_a_bom_and_names_the_line_of_bad_utf8() {
        assert_eq!(text(b"\xEF\xBB\xBFab".to_vec()).unwrap(), "ab");
        let e = text(b"ok\nfine\nba\xFFd".to_vec()).unwrap_err();
        assert_eq!(e.to_string(), "line 3, byte 3: not valid UTF-8 text");
    }
}
