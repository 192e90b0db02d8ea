//! `rgmp scene`: render a simulated scene to PNG and write its ground truth as JSON.

use anyhow::{Context, Result};
use rgmp::robot::Robot;
use rgmp::scene::{RenderOptions, Scene, SceneConfig};
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scene seed: the same seed gives the same image, byte for byte.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Comma-separated object names (fanta, sprite, coke, squashed_coke, tissue, spray, hand,
    /// cup, box).
    #[arg(long, value_delimiter = ',', required = true)]
    pub objects: Vec<String>,
    /// Output PNG (RGB).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the ground truth (camera, object poses, boxes, skills, expert targets).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Also write depth as a 16-bit PNG in millimetres.
    #[arg(long)]
    pub depth: Option<PathBuf>,
    /// Also write instance ids as a 16-bit PNG (0 table, i+1 object i, 1000 robot).
    #[arg(long)]
    pub ids: Option<PathBuf>,
    #[arg(long, default_value_t = 640)]
    pub width: u32,
    #[arg(long, default_value_t = 480)]
    pub height: u32,
    /// No appearance jitter (light, colour, camera shake).
    #[arg(long)]
    pub exact: bool,
    /// Do not draw the arm.
    #[arg(long)]
    pub no_robot: bool,
}

pub fn run(args: Args) -> Result<()> {
    let robot = Robot::default_arm().context("loading the embedded robot")?;
    let names: Vec<&str> = args.objects.iter().map(|s| s.trim()).collect();
    let mut cfg = SceneConfig::new(args.seed, &names).with_size(args.width, args.height);
    if args.exact {
        cfg = cfg.exact();
    }
    let scene = Scene::generate(&cfg, &robot).context("making the scene")?;
    let frame = scene.render(
        &robot,
        &RenderOptions {
            draw_robot: !args.no_robot,
            ..RenderOptions::default()
        },
    );
    frame
        .rgb
        .save(&args.out)
        .with_context(|| format!("writing {}", args.out.display()))?;
    if let Some(p) = &args.depth {
        frame
            .depth_mm_image()
            .save(p)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    if let Some(p) = &args.ids {
        frame
            .ids_image()
            .save(p)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    if let Some(p) = &args.json {
        let desc = scene.describe(&robot);
        let text = serde_json::to_string_pretty(&desc)?;
        std::fs::write(p, text).with_context(|| format!("writing {}", p.display()))?;
    }
    for o in &scene.objects {
        let [x1, y1, x2, y2] = o.bbox_px;
        println!(
            "{:<14} {:<10} at ({:.3}, {:.3}) m  box [{x1:.0}, {y1:.0}, {x2:.0}, {y2:.0}] px",
            o.name,
            o.skill.as_str(),
            o.position().x,
            o.position().y
        );
    }
    println!("wrote {}", args.out.display());
    Ok(())
}
