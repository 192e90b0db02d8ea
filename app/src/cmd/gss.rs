//! `rgmp gss`: run the geometric-prior skill selector on one image and print (or write as
//! JSON) the target, its shape cues, every rule tested and the chosen skill.

use super::common::CameraArgs;
use anyhow::{bail, Context, Result};
use rgmp::gss::{
    BoxConvention, Gss, GssDecision, NamesOnlySelector, RuleSelector, RuleSet, VlmClient,
    VlmConfig, VlmGrounder, VlmSkillSelector,
};
use std::path::{Path, PathBuf};
use std::time::Duration;

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum SelectorKind {
    /// The geometric-prior rules (default).
    Rules,
    /// The paper's second VLM call (needs --vlm-url and --vlm-model).
    Vlm,
    /// Skill from the object's name only (the paper's Qwen-VL baseline).
    Names,
}

#[derive(clap::Args, Debug)]
pub struct Args {
    /// What the user asked for, e.g. "hand me the crushed can".
    #[arg(long)]
    pub instruction: String,
    /// RGB image (PNG or JPEG).
    #[arg(long)]
    pub image: PathBuf,
    /// Rules file (TOML) replacing the shipped rules.
    #[arg(long)]
    pub rules: Option<PathBuf>,
    #[command(flatten)]
    pub camera: CameraArgs,
    /// Ground with an OpenAI-compatible VLM at this URL instead of offline.
    #[arg(long)]
    pub vlm_url: Option<String>,
    /// The VLM model name (with --vlm-url).
    #[arg(long)]
    pub vlm_model: Option<String>,
    /// Environment variable holding the API key (never printed).
    #[arg(long, default_value = "RGMP_VLM_API_KEY")]
    pub vlm_key_env: String,
    /// What the VLM's box numbers mean: qwen2.5 (pixels of the resized image), qwen3 (0-1000),
    /// absolute (pixels of the image sent).
    #[arg(long, default_value = "qwen2.5")]
    pub vlm_boxes: String,
    /// Seconds per VLM attempt.
    #[arg(long, default_value_t = 30.0)]
    pub vlm_timeout: f64,
    /// Extra attempts after a timeout or 5xx.
    #[arg(long, default_value_t = 2)]
    pub vlm_retries: u32,
    /// How to choose the skill.
    #[arg(long, value_enum, default_value_t = SelectorKind::Rules)]
    pub selector: SelectorKind,
    /// Segment with a YOLOv8-seg ONNX model instead of the built-in segmenter.
    #[arg(long)]
    pub yolo: Option<PathBuf>,
    /// Write the target's mask as a PNG.
    #[arg(long)]
    pub mask_out: Option<PathBuf>,
    /// Print the decision as JSON.
    #[arg(long)]
    pub json: bool,
}

fn vlm_client(args: &Args) -> Result<Option<VlmClient>> {
    let Some(url) = &args.vlm_url else {
        if args.vlm_model.is_some() {
            bail!("--vlm-model needs --vlm-url");
        }
        return Ok(None);
    };
    let Some(model) = &args.vlm_model else {
        bail!("--vlm-url needs --vlm-model");
    };
    if !(args.vlm_timeout.is_finite() && args.vlm_timeout > 0.0) {
        bail!("--vlm-timeout must be a positive number of seconds");
    }
    let mut cfg = VlmConfig::new(url, model);
    cfg.api_key_env = Some(args.vlm_key_env.clone());
    cfg.timeout = Duration::from_secs_f64(args.vlm_timeout);
    cfg.retries = args.vlm_retries;
    cfg.boxes = args
        .vlm_boxes
        .parse::<BoxConvention>()
        .context("--vlm-boxes")?;
    Ok(Some(
        VlmClient::new(cfg).context("setting up the VLM client")?,
    ))
}

pub fn run(args: Args) -> Result<()> {
    let image = rgmp::image_input::read_image(&args.image).context("reading the image")?;
    let (camera, depth) = args.camera.load(image.width(), image.height())?;
    let client = vlm_client(&args)?;
    let mut gss = Gss::offline();
    if let Some(p) = &args.yolo {
        gss = gss.with_segmenter(
            rgmp::gss::yolo::YoloSegmenter::load(p, Default::default())
                .context("loading the YOLO model")?,
        );
    }
    if let Some(c) = &client {
        gss = gss.with_grounder(VlmGrounder { client: c.clone() });
    }
    gss = match args.selector {
        SelectorKind::Rules => {
            let rules = match &args.rules {
                Some(p) => RuleSet::load(p)?,
                None => RuleSet::builtin(),
            };
            gss.with_selector(RuleSelector { rules })
        }
        SelectorKind::Names => gss.with_selector(NamesOnlySelector),
        SelectorKind::Vlm => {
            let Some(c) = &client else {
                bail!("--selector vlm needs --vlm-url and --vlm-model");
            };
            gss.with_selector(VlmSkillSelector { client: c.clone() })
        }
    };
    if args.rules.is_some() && args.selector != SelectorKind::Rules {
        bail!("--rules only applies to --selector rules");
    }
    let d = gss
        .select_with_depth(&args.instruction, &image, &camera, depth.as_deref())
        .with_context(|| format!("GSS on {}", args.image.display()))?;
    if let Some(p) = &args.mask_out {
        d.mask
            .to_image()
            .save(p)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&d)?);
    } else {
        print_human(&d, args.rules.as_deref());
    }
    Ok(())
}

fn fmt_m(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.3} m")).unwrap_or_else(|| "-".into())
}

fn print_human(d: &GssDecision, rules: Option<&Path>) {
    let b = d.target.bbox_px;
    println!(
        "target    {}  box [{:.0}, {:.0}, {:.0}, {:.0}]  score {:.2}  ({} grounder, {} segmenter)",
        d.target.label, b[0], b[1], b[2], b[3], d.target.score, d.grounder, d.segmenter
    );
    if let Some(r) = &d.target.raw_reply {
        println!("vlm reply {r}");
    }
    let c = &d.cues;
    println!(
        "cues      {}  width {}  depth {}  height {}  clearance {}{}",
        c.posture.as_str(),
        fmt_m(c.width_m),
        fmt_m(c.depth_m),
        fmt_m(c.height_m),
        c.clearance_m
            .map(|x| format!("{x:.3} m"))
            .unwrap_or_else(|| "clear".into()),
        if c.occluded {
            "  (partly occluded)"
        } else {
            ""
        }
    );
    println!(
        "          area {:.0} px  perimeter {:.0} px  circularity {:.2}  aspect {:.2}  solidity {:.2}  extent {:.2}",
        c.area_px, c.perimeter_px, c.circularity, c.aspect_ratio, c.solidity, c.extent
    );
    if !d.rule_trace.is_empty() {
        println!(
            "rules     {}",
            rules
                .map(|p| p.display().to_string())
                .unwrap_or_else(|| "built-in".into())
        );
        for r in &d.rule_trace {
            let inputs: Vec<String> = r.inputs.iter().map(|(k, v)| format!("{k}={v}")).collect();
            println!(
                "  {} {:<30} {:<60} {}",
                if r.result { "✓" } else { "✗" },
                r.rule,
                r.when,
                inputs.join(" ")
            );
        }
    }
    println!(
        "skill     {}  ({}{}: {})",
        d.skill,
        d.selector,
        d.fired_rule
            .as_ref()
            .map(|r| format!(" rule {r}"))
            .unwrap_or_default(),
        d.reason
    );
    if let Some(r) = &d.selector_reply {
        println!("vlm reply {r}");
    }
    let t = &d.timings;
    println!(
        "time      segment {:.1} ms, cues {:.1} ms, ground {:.1} ms, select {:.1} ms, total {:.1} ms",
        t.segment_ms, t.cues_ms, t.ground_ms, t.select_ms, t.total_ms
    );
}
