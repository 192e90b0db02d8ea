//! Command-line arguments shared by several subcommands (flattened into each), and the one
//! place that turns them into a camera, a pipeline or a Rerun logger.

use anyhow::{bail, Context, Result};
use rgmp::gmm::RefineMode;
use rgmp::gss::{Gss, NamesOnlySelector, RuleSelector, RuleSet};
use rgmp::pipeline::Rgmp;
use rgmp::robot::Robot;
use rgmp::scene::Camera;
use rgmp::skills::SkillLibrary;
use std::path::{Path, PathBuf};

/// Where an image was taken: calibration and optional depth.
#[derive(clap::Args, Debug)]
pub struct CameraArgs {
    /// Camera calibration as JSON: a camera object or a scene JSON with a "camera" field
    /// (`rgmp scene --json`). Default: the simulated head camera for the image size.
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// Depth as a 16-bit PNG in millimetres (`rgmp scene --depth`); 0 = no depth.
    #[arg(long)]
    pub depth: Option<PathBuf>,
}

impl CameraArgs {
    /// The camera and depth for an image of `width × height`.
    pub fn load(&self, width: u32, height: u32) -> Result<(Camera, Option<Vec<f32>>)> {
        let camera = match &self.camera {
            Some(p) => load_camera(p)?,
            None => Camera::head(width, height),
        };
        let depth = match &self.depth {
            Some(p) => Some(load_depth(p, width, height)?),
            None => None,
        };
        Ok((camera, depth))
    }
}

/// A skill library and how the pipeline runs over it.
#[derive(clap::Args, Debug)]
pub struct PipelineArgs {
    /// Skill library folder (`rgmp train --out` or `rgmp demo`'s `skills/`).
    #[arg(long)]
    pub skills: PathBuf,
    /// GSS rules file (TOML) replacing the shipped rules.
    #[arg(long)]
    pub rules: Option<PathBuf>,
    /// GMM refinement: none (the default, from measurements: see
    /// `rgmp::pipeline::DEFAULT_REFINE`), project (onto the nearest component's 95 %
    /// ellipsoid) or snap (the paper's: to the nearest mean).
    #[arg(long, default_value_t = rgmp::pipeline::DEFAULT_REFINE)]
    pub refine: RefineMode,
    /// How GSS picks the skill: rules (the geometric priors; the default) or names (the
    /// paper's "Qwen-VL" baseline: the skill follows from the object's name alone).
    #[arg(long, value_enum, default_value_t = Selector::Rules)]
    pub selector: Selector,
}

/// The skill selectors `--selector` offers.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum Selector {
    Rules,
    Names,
}

impl PipelineArgs {
    /// The pipeline with the offline GSS (and the rules file, if any) over the library.
    pub fn build(&self) -> Result<Rgmp> {
        let library = SkillLibrary::load(&self.skills).context("loading the skill library")?;
        let mut gss = Gss::offline();
        match (self.selector, &self.rules) {
            (Selector::Rules, Some(p)) => {
                gss = gss.with_selector(RuleSelector {
                    rules: RuleSet::load(p)?,
                });
            }
            (Selector::Rules, None) => {}
            (Selector::Names, None) => gss = gss.with_selector(NamesOnlySelector),
            (Selector::Names, Some(_)) => bail!("--rules applies to --selector rules only"),
        }
        let robot = Robot::default_arm().context("loading the embedded robot")?;
        let mut rgmp = Rgmp::new(gss, library, robot);
        rgmp.config.refine = self.refine;
        Ok(rgmp)
    }
}

/// Where traces go in Rerun.
#[derive(clap::Args, Debug)]
pub struct RerunArgs {
    /// Save to a Rerun recording (.rrd).
    #[arg(long)]
    pub rrd: Option<PathBuf>,
    /// Stream to a running Rerun viewer (default address when no value is given).
    #[arg(long, num_args = 0..=1, default_missing_value = "")]
    pub connect: Option<String>,
    #[command(flatten)]
    pub images: RrdImageArgs,
}

/// How camera frames are stored in a Rerun recording.
#[derive(clap::Args, Debug, Clone, Copy)]
pub struct RrdImageArgs {
    /// Camera frames in the recording: jpeg (small; the default), png (lossless) or raw
    /// (exact pixels, about 20x larger than jpeg).
    #[arg(long, value_enum, default_value_t = RrdImages::Jpeg)]
    pub rrd_images: RrdImages,
    /// JPEG quality (1-100) with --rrd-images jpeg.
    #[arg(long, default_value_t = 85)]
    pub rrd_jpeg_quality: u8,
}

#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum RrdImages {
    Jpeg,
    Png,
    Raw,
}

impl RrdImageArgs {
    pub fn codec(&self) -> Result<rgmp_rerun::ImageCodec> {
        use rgmp_rerun::ImageCodec;
        Ok(match self.rrd_images {
            RrdImages::Raw => ImageCodec::Raw,
            RrdImages::Png => ImageCodec::Png,
            RrdImages::Jpeg => {
                let quality = self.rrd_jpeg_quality;
                if !(1..=100).contains(&quality) {
                    bail!("--rrd-jpeg-quality must be in 1..=100, got {quality}");
                }
                ImageCodec::Jpeg { quality }
            }
        })
    }
}

impl RerunArgs {
    /// A trace logger for `rgmp`'s skills and robot, or `None` when neither flag is given.
    pub fn logger(&self, rgmp: &Rgmp) -> Result<Option<rgmp_rerun::TraceLogger>> {
        if self.rrd.is_none() && self.connect.is_none() {
            return Ok(None);
        }
        let sink = rgmp_rerun::sink(self.rrd.as_deref(), self.connect.as_deref());
        let codec = self.images.codec()?;
        Ok(Some(
            rgmp_rerun::TraceLogger::new(sink, &rgmp.skills, &rgmp.robot)?.with_image_codec(codec),
        ))
    }
}

fn load_camera(path: &Path) -> Result<Camera> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display()))?;
    let cam = v.get("camera").cloned().unwrap_or(v);
    serde_json::from_value(cam).with_context(|| {
        format!(
            "{}: expected a camera {{\"intrinsics\": {{..}}, \"world_from_camera\": {{..}}}} or a \
             scene JSON with a \"camera\" field",
            path.display()
        )
    })
}

fn load_depth(path: &Path, w: u32, h: u32) -> Result<Vec<f32>> {
    let img = image::open(path)
        .with_context(|| format!("reading depth {}", path.display()))?
        .into_luma16();
    if img.dimensions() != (w, h) {
        bail!(
            "depth {} is {}x{} but the image is {w}x{h}",
            path.display(),
            img.width(),
            img.height()
        );
    }
    Ok(img
        .into_raw()
        .into_iter()
        .map(|mm| {
            if mm == 0 {
                f32::INFINITY
            } else {
                mm as f32 / 1000.0
            }
        })
        .collect())
}

/// Progress of a counted job on stderr: one self-overwriting line on a terminal; on a log (CI,
/// a file) a plain line at every tenth of the way and at the end, so a non-interactive log
/// still shows where a long job is.
pub struct Progress {
    label: String,
    started: std::time::Instant,
    terminal: bool,
    last_tenth: usize,
}

impl Progress {
    pub fn new(label: impl Into<String>) -> Self {
        use std::io::IsTerminal as _;
        Progress {
            label: label.into(),
            started: std::time::Instant::now(),
            terminal: std::io::stderr().is_terminal(),
            last_tenth: 0,
        }
    }

    /// Reports `done` of `total` (call after each item).
    pub fn update(&mut self, done: usize, total: usize) {
        let elapsed = self.started.elapsed().as_secs_f64();
        let eta = elapsed / done.max(1) as f64 * total.saturating_sub(done) as f64;
        let line = format!("{} {done}/{total}  ({eta:.1} s left)", self.label);
        if self.terminal {
            eprint!("\r{line}   ");
            if done >= total {
                eprintln!();
            }
        } else {
            let tenth = done * 10 / total.max(1);
            if tenth > self.last_tenth || done >= total {
                self.last_tenth = tenth;
                eprintln!("{line}");
            }
        }
    }
}
