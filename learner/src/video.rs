//! Videos of evaluated episodes (`learner eval --video DIR`): one MP4 per episode, encoded by
//! ffmpeg (H.264, yuv420p) from the env's RGB frames piped in raw, or one PNG per episode for
//! envs whose pictures are strips (the corridor), its steps stacked top to bottom. An episode's
//! file holds one picture per agent step: what the agent saw when it acted.
use anyhow::{bail, Context, Result};
use soap_envs::Frame;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};

/// The encoder: `$SOAP_FFMPEG`, else `ffmpeg` on the PATH (Debian's `ffmpeg` package).
fn ffmpeg() -> String {
    std::env::var("SOAP_FFMPEG").unwrap_or_else(|_| "ffmpeg".to_owned())
}

/// Fails with what to install when ffmpeg cannot run.
pub fn check_ffmpeg() -> Result<()> {
    let ok = Command::new(ffmpeg())
        .arg("-version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if !ok {
        bail!(
            "--video needs ffmpeg: `{}` does not run (install Debian's ffmpeg package, `make video-tools`, or set SOAP_FFMPEG)",
            ffmpeg()
        );
    }
    Ok(())
}

/// One episode being written.
enum Episode {
    /// An ffmpeg process reading raw RGB frames of one size on its stdin.
    Video {
        child: Child,
        stdin: ChildStdin,
        size: (usize, usize),
        path: PathBuf,
    },
    /// Strips kept until the episode ends.
    Strips(Vec<Frame>),
}

/// Writes the first `limit` episodes' pictures into `dir`, named `episode-000.mp4` (or `.png`).
pub struct Recorder {
    dir: PathBuf,
    fps: u32,
    limit: usize,
    current: Option<Episode>,
    /// The files written (one per finished episode), with their number of pictures.
    pub written: Vec<(PathBuf, usize)>,
    frames: usize,
}

impl Recorder {
    /// A recorder into `dir` (created) at `fps` frames a second for the first `limit` episodes.
    pub fn new(dir: &Path, fps: u32, limit: usize) -> Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            fps,
            limit,
            current: None,
            written: Vec::new(),
            frames: 0,
        })
    }

    /// Adds the picture of one step; `episode_start` ends the episode before it.
    pub fn push(&mut self, frame: Option<&Frame>, episode_start: bool) -> Result<()> {
        if episode_start && self.current.is_some() {
            self.finish()?;
        }
        if self.written.len() >= self.limit {
            return Ok(());
        }
        let Some(frame) = frame else {
            bail!(
                "the env has no pictures to record (a native MuJoCo env in a build without the gymnasium bridge, or a gym \
                 env whose render mode is not rgb_array)"
            );
        };
        if self.current.is_none() {
            self.current = Some(self.start(frame)?);
            self.frames = 0;
        }
        match self.current.as_mut() {
            Some(Episode::Video { stdin, size, path, .. }) => {
                if *size != (frame.width, frame.height) {
                    bail!("{}: the env's pictures changed size mid-episode", path.display());
                }
                stdin.write_all(&frame.rgb).context("ffmpeg stopped reading frames")?;
            }
            Some(Episode::Strips(frames)) => frames.push(frame.clone()),
            None => {}
        }
        self.frames += 1;
        Ok(())
    }

    /// Ends the episode being written, if any, and waits for its file.
    pub fn finish(&mut self) -> Result<()> {
        let Some(episode) = self.current.take() else {
            return Ok(());
        };
        let path = match episode {
            Episode::Video {
                mut child, stdin, path, ..
            } => {
                drop(stdin);
                let status = child.wait().context("waiting for ffmpeg")?;
                if !status.success() {
                    bail!("ffmpeg failed writing {} ({status})", path.display());
                }
                path
            }
            Episode::Strips(frames) => {
                let path = self.path("png");
                write_png(&path, &frames)?;
                path
            }
        };
        self.written.push((path, self.frames));
        Ok(())
    }

    fn path(&self, ext: &str) -> PathBuf {
        self.dir.join(format!("episode-{:03}.{ext}", self.written.len()))
    }

    fn start(&self, frame: &Frame) -> Result<Episode> {
        if frame.strip {
            return Ok(Episode::Strips(Vec::new()));
        }
        let path = self.path("mp4");
        let size = format!("{}x{}", frame.width, frame.height);
        let mut child = Command::new(ffmpeg())
            .args(["-loglevel", "error", "-y", "-f", "rawvideo", "-pixel_format", "rgb24"])
            .args(["-video_size", &size, "-framerate", &self.fps.to_string(), "-i", "-"])
            // H.264 in yuv420p needs even sides: pad an odd one by a pixel.
            .args([
                "-vf",
                "pad=ceil(iw/2)*2:ceil(ih/2)*2",
                "-c:v",
                "libx264",
                "-pix_fmt",
                "yuv420p",
            ])
            .arg(&path)
            .stdin(Stdio::piped())
            .spawn()
            .with_context(|| format!("starting {}", ffmpeg()))?;
        let stdin = child.stdin.take().context("ffmpeg's stdin")?;
        Ok(Episode::Video {
            child,
            stdin,
            size: (frame.width, frame.height),
            path,
        })
    }
}

/// The strips of one episode stacked top to bottom into an RGB PNG.
fn write_png(path: &Path, frames: &[Frame]) -> Result<()> {
    let width = frames.first().map_or(1, |f| f.width);
    let mut rgb = Vec::new();
    for f in frames {
        if f.width != width {
            bail!("{}: the env's strips changed width mid-episode", path.display());
        }
        rgb.extend_from_slice(&f.rgb);
    }
    let height = frames.iter().map(|f| f.height).sum::<usize>();
    let file = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width as u32, height as u32);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(&rgb)?;
    writer.finish()?;
    Ok(())
}
