//! A backbone pretrained on auxiliary targets from simulated scenes, for a skill's training to
//! start from ([`super::train::train_from`]).
//!
//! Forty demonstrations per skill teach a network little about where things are; a simulated
//! scene says it for free. [`samples`] renders scenes of every catalogue object as the target
//! (up to two distractors), stabilised and masked by GSS exactly as a demonstration is, and
//! labels each with [`auxiliary_target`]: the target's grasp point, its height and the
//! direction of its grasp axis, from the scene's ground truth. No expert plans, no joint
//! targets, and the scene seeds start at [`SEED_BASE`], far from any demonstration's or
//! evaluation trial's.
//!
//! ```
//! use rgmp::argn::pretrain::{auxiliary_target, AUX_NAMES};
//! use rgmp::robot::Robot;
//! use rgmp::scene::{Scene, SceneConfig};
//! let robot = Robot::default_arm().unwrap();
//! let scene = Scene::generate(&SceneConfig::new(3, &["fanta"]), &robot).unwrap();
//! let aux = auxiliary_target(&scene.objects[0]);
//! assert_eq!(AUX_NAMES.len(), aux.len());
//! // An upright can's grasp point stands inside its footprint, below its top.
//! let p = scene.objects[0].position();
//! assert!((aux[0] - p.x).hypot(aux[1] - p.y) < 0.04 && aux[2] < aux[3]);
//! ```

use super::data::{Normalization, Sample};
use super::{Argn, ArgnConfig, ArgnError};
use crate::calib::TableEdges;
use crate::collect::{distractors_for, instruction_for, Distractors};
use crate::gss::Gss;
use crate::robot::Robot;
use crate::scene::catalog::Approach;
use crate::scene::{Camera, Object, RenderOptions, Scene, SceneConfig, OBJECT_NAMES};
use crate::types::{JointTarget, DOF};
use rayon::prelude::*;
use std::fmt;
use std::str::FromStr;

/// First scene seed of pretraining scenes (scene `i` has `SEED_BASE + seed * 1_000_000 + i`).
/// Demonstrations use `seed * 100_000 + …` and evaluation trials `seed * 1_000_003 + …`, both
/// below 10^12 for any seed under 10^6.
pub const SEED_BASE: u64 = 7_000_000_000_000;

/// What each auxiliary output is, in order.
pub const AUX_NAMES: [&str; DOF] = [
    "grasp point x (m)",
    "grasp point y (m)",
    "grasp point z (m)",
    "top height (m)",
    "grasp axis cos 2θ",
    "grasp axis sin 2θ",
];

/// The auxiliary target of an object, from the scene's ground truth (see [`AUX_NAMES`]): its
/// own skill's grasp point in the world, the height of its top, and the world direction that
/// fixes its grasp's yaw (a lying can's body, a hand's palm, a box's face) as a doubled-angle
/// unit vector; `(0, 0)` when any yaw does (an upright can).
pub fn auxiliary_target(object: &Object) -> [f64; DOF] {
    let g = object.world_from_object * object.grasp.point;
    let top = object.top();
    let axis = match (object.grasp.close_across, object.grasp.approach) {
        (Some(a), _) | (None, Approach::Fixed(a)) => Some(a),
        (None, Approach::Faces) => Some(k::nalgebra::Vector3::x()),
        (None, Approach::Radial | Approach::Down) => None,
    };
    let [c, s] = axis.map_or([0.0, 0.0], |a| {
        let w = object.world_from_object.rotation * a;
        let t = 2.0 * w.y.atan2(w.x);
        [t.cos(), t.sin()]
    });
    [g.x, g.y, g.z, top, c, s]
}

/// How many pretraining scenes to make, from which seed, at which size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PretrainData {
    pub scenes: usize,
    pub seed: u64,
    pub width: u32,
    pub height: u32,
}

impl PretrainData {
    /// `scenes` scenes at the demonstrations' 640×480.
    pub fn new(scenes: usize, seed: u64) -> Self {
        PretrainData {
            scenes,
            seed,
            width: 640,
            height: 480,
        }
    }
}

/// Pretraining samples and what they show.
#[derive(Debug, Clone)]
pub struct PretrainSet {
    pub samples: Vec<Sample>,
    /// The target object of each sample.
    pub targets: Vec<&'static str>,
    /// Scenes left out: the table's edges or the target not found.
    pub skipped: usize,
}

/// The pretraining samples: scene `i` has target `OBJECT_NAMES[i % 9]` and up to two
/// distractors; its image is stabilised by `table` and the target masked by `gss` for the
/// instruction a demonstration of it carries, as [`crate::skills::demo_samples`] does. A scene
/// whose edges or target GSS does not find is left out (and counted).
pub fn samples(
    robot: &Robot,
    gss: &Gss,
    table: &TableEdges,
    data: &PretrainData,
) -> Result<PretrainSet, ArgnError> {
    let pool: Vec<String> = OBJECT_NAMES.iter().map(|s| s.to_string()).collect();
    let distractors = Distractors::Random { pool, max: 2 };
    let camera = Camera::head(data.width, data.height);
    let made: Vec<Option<(&'static str, Sample)>> = (0..data.scenes)
        .into_par_iter()
        .map(|i| {
            let seed = SEED_BASE + data.seed * 1_000_000 + i as u64;
            let target = OBJECT_NAMES[i % OBJECT_NAMES.len()];
            let mut names = vec![target.to_string()];
            names.extend(distractors_for(&distractors, target, seed));
            let refs: Vec<&str> = names.iter().map(String::as_str).collect();
            let cfg = SceneConfig::new(seed, &refs).with_size(data.width, data.height);
            let scene = Scene::generate(&cfg, robot)
                .map_err(|e| ArgnError::Data(format!("pretraining scene {seed}: {e}")))?;
            let frame = scene.render(robot, &RenderOptions::default());
            let Ok(st) =
                crate::calib::stabilize(&frame.rgb, Some(frame.depth.as_slice()), &camera, table)
            else {
                return Ok(None);
            };
            let Ok(d) = gss.select_with_depth(
                &instruction_for(target),
                &st.rgb,
                &camera,
                st.depth.as_deref(),
            ) else {
                return Ok(None);
            };
            let sample = Sample {
                image: st.rgb,
                mask: Some(d.mask.to_image()),
                geometry: None,
                target: JointTarget(auxiliary_target(&scene.objects[0])),
            };
            Ok(Some((target, sample)))
        })
        .collect::<Result<_, ArgnError>>()?;
    let skipped = made.iter().filter(|s| s.is_none()).count();
    let (targets, samples) = made.into_iter().flatten().unzip();
    Ok(PretrainSet {
        samples,
        targets,
        skipped,
    })
}

/// Where a skill's network starts from instead of fresh weights
/// ([`crate::skills::SkillTraining::init`]).
///
/// ```
/// use rgmp::argn::pretrain::Backbone;
/// use rgmp::argn::{ArgnConfig, Head, Preset};
/// let shipped: Backbone = "shipped".parse().unwrap();
/// let net = shipped.load().unwrap();
/// let mut small = ArgnConfig::preset(Preset::Small);
/// small.target_channel = true;
/// small.head = Head::Keypoints;
/// assert_eq!(net.config(), &small);
/// assert_eq!("runs/pre".parse::<Backbone>().unwrap(), Backbone::Folder("runs/pre".into()));
/// ```
#[derive(Debug, Clone, PartialEq)]
pub enum Backbone {
    /// The backbone shipped with rgmp, in the binary: the `small` preset with the target
    /// mask channel and the keypoint head, made by `rgmp pretrain --epochs 24` (seed 0, 900
    /// scenes; `core/models/argn-small-backbone`, 4.6 MB).
    Shipped,
    /// A checkpoint folder (`rgmp pretrain --out`).
    Folder(std::path::PathBuf),
}

/// The shipped backbone's files ([`Backbone::Shipped`]).
const SHIPPED_DIR: &str = "core/models/argn-small-backbone";
const SHIPPED_CONFIG: &str = include_str!("../../models/argn-small-backbone/config.json");
const SHIPPED_NORM: &str = include_str!("../../models/argn-small-backbone/normalization.json");
const SHIPPED_MODEL: &[u8] = include_bytes!("../../models/argn-small-backbone/model.safetensors");

impl Backbone {
    /// The shipped backbone's architecture.
    pub fn shipped_config() -> Result<ArgnConfig, ArgnError> {
        ArgnConfig::from_json_str(
            SHIPPED_CONFIG,
            &std::path::Path::new(SHIPPED_DIR).join("config.json"),
        )
    }

    /// Reads and checks its weights.
    pub fn load(&self) -> Result<Argn, ArgnError> {
        match self {
            Backbone::Folder(dir) => Argn::load(dir),
            Backbone::Shipped => {
                let dir = std::path::Path::new(SHIPPED_DIR);
                let config = Backbone::shipped_config()?;
                let norm =
                    Normalization::from_json_str(SHIPPED_NORM, &dir.join("normalization.json"))?;
                Argn::from_safetensors(&config, norm, SHIPPED_MODEL, &dir.join("model.safetensors"))
            }
        }
    }
}

impl fmt::Display for Backbone {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Backbone::Shipped => f.write_str("shipped"),
            Backbone::Folder(dir) => write!(f, "{}", dir.display()),
        }
    }
}

impl FromStr for Backbone {
    type Err = std::convert::Infallible;
    /// `shipped`, or a checkpoint folder's path.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Ok(match s {
            "shipped" => Backbone::Shipped,
            dir => Backbone::Folder(dir.into()),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pretraining_samples_are_masked_and_labelled_from_the_ground_truth() {
        let robot = Robot::default_arm().unwrap();
        let data = PretrainData {
            scenes: 4,
            seed: 0,
            width: 320,
            height: 240,
        };
        let set = samples(&robot, &Gss::offline(), &TableEdges::SIMULATED, &data).unwrap();
        let made = &set.samples;
        assert_eq!(made.len() + set.skipped, 4);
        assert!(made.len() >= 3, "{} of 4 scenes left out", set.skipped);
        assert_eq!(set.targets.len(), made.len());
        assert!(set.targets.iter().all(|t| OBJECT_NAMES[..4].contains(t)));
        for s in made {
            let mask = s.mask.as_ref().expect("a GSS mask");
            assert_eq!(mask.dimensions(), (320, 240));
            assert!(mask.pixels().any(|p| p.0[0] > 0));
            assert!(s.target.0.iter().all(|v| v.is_finite()));
            // On the table, in front of the robot.
            assert!(s.target.0[0] > 0.1 && s.target.0[2] > 0.0 && s.target.0[3] > 0.0);
        }
        // The same scenes again: the same samples.
        let again = samples(&robot, &Gss::offline(), &TableEdges::SIMULATED, &data).unwrap();
        assert_eq!(made[0].target, again.samples[0].target);
        assert_eq!(made[0].image, again.samples[0].image);
    }

    #[test]
    fn the_grasp_axis_of_a_lying_can_turns_with_it_and_a_standing_one_has_none() {
        let robot = Robot::default_arm().unwrap();
        let aux = |name: &str, seed: u64| {
            let scene = Scene::generate(&SceneConfig::new(seed, &[name]), &robot).unwrap();
            (auxiliary_target(&scene.objects[0]), scene.objects[0].yaw())
        };
        let (standing, _) = aux("fanta", 1);
        assert_eq!([standing[4], standing[5]], [0.0, 0.0]);
        let (lying, _) = aux("squashed_coke", 1);
        assert!((lying[4].hypot(lying[5]) - 1.0).abs() < 1e-9);
        // Seeds place the can at other yaws: the axis follows.
        let other = (2..12)
            .map(|s| aux("squashed_coke", s).0)
            .find(|a| (a[4] - lying[4]).abs() > 0.1);
        assert!(other.is_some());
    }
}
