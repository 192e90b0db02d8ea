//! rgmp: the RGMP policy (Recurrent Geometric-prior Multimodal Policy) as a library.
//!
//! Data flows one way: a [`scene`] (or a camera and a robot) gives an observation; the
//! geometric-prior skill selector picks a skill; ARGN regresses a joint target; the GMM
//! refines it; views read the resulting trace. This crate holds everything but the GUI.
//!
//! ```
//! use rgmp::{robot::Robot, scene::{Scene, SceneConfig}};
//! let robot = Robot::default_arm().unwrap();
//! let scene = Scene::generate(&SceneConfig::new(7, &["fanta", "tissue"]), &robot).unwrap();
//! assert_eq!(scene.objects.len(), 2);
//! ```

pub mod argn;
pub mod baselines;
pub mod calib;
pub mod collect;
pub mod eval;
pub mod expert;
pub mod geometry;
pub mod gmm;
pub mod gss;
pub mod image_input;
pub mod library;
pub mod motion;
pub mod parallel;
pub mod physics;
pub mod pipeline;
pub mod record;
pub mod robot;
pub mod scene;
pub mod skills;
pub mod tool_space;
pub mod types;

pub use types::{JointTarget, Skill};
