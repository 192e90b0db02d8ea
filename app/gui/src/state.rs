//! The app's model: [`AppState`] is plain data that panels read; [`Action`] is everything that
//! can happen (a click, a key, a tick, a worker's answer); [`AppState::apply`] is the one place
//! that changes state. Tests and the headless mode drive the same actions the widgets send.

use crate::record::{RecMsg, RecorderHandle, FRAME_HZ};
use crate::teleop::{Jog, Teleop};
use crate::timeline::{self, Opened};
use crate::workers::Workers;
use rgmp::gmm::{RefineMode, Refinement};
use rgmp::gss::{box_iou, VlmSkillSelector};
use rgmp::gss::{parse_instruction, Gss, NamesOnlySelector, VlmClient, VlmConfig, VlmGrounder};
use rgmp::library::{build_library, LibraryBuild};
use rgmp::pipeline::{GroundTruth, Observation, Rgmp, Trace};
use rgmp::record::{EpisodeMeta, JointSample, Provenance, Timestamp};
use rgmp::robot::{CollisionWorld, LinkPoses, Robot};
use rgmp::scene::{Scene, SceneConfig, OBJECT_NAMES};
use rgmp::skills::{GmmEeView, SkillLibrary};
use rgmp::{JointTarget, Skill};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

/// How GSS picks the skill.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Selector {
    /// Geometric-prior rules (the paper's GSS, offline).
    Rules,
    /// The names-only baseline (skill from the object's name).
    Names,
    /// A VLM (OpenAI-compatible) grounds the target and picks the skill.
    Vlm,
}

impl Selector {
    pub const ALL: [Selector; 3] = [Selector::Rules, Selector::Names, Selector::Vlm];
    pub fn label(self) -> &'static str {
        match self {
            Selector::Rules => "rules",
            Selector::Names => "names",
            Selector::Vlm => "VLM",
        }
    }
}

/// Where the skill library is.
#[derive(Debug, Clone, PartialEq)]
pub enum Library {
    /// None loaded; the message says why (and the app offers to build one).
    Missing(String),
    Loading(PathBuf),
    Building {
        fraction: f32,
        what: String,
    },
    Ready {
        root: PathBuf,
        skills: Vec<Skill>,
    },
    Failed(String),
}

/// Which decay map the camera shows over the image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DecayLayer {
    Off,
    Stage(usize),
    Mean,
}

/// Toggles of the camera panel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraLayers {
    pub target_box: bool,
    pub label: bool,
    pub mask: bool,
    pub instances: bool,
    pub decay: DecayLayer,
    pub decay_opacity: f32,
    pub tcp_points: bool,
}

impl Default for CameraLayers {
    fn default() -> Self {
        CameraLayers {
            target_box: true,
            label: true,
            mask: true,
            instances: true,
            decay: DecayLayer::Off,
            decay_opacity: 0.6,
            tcp_points: true,
        }
    }
}

/// The 3-D view's camera (orbit about a target) and toggles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View3d {
    pub yaw_deg: f32,
    pub pitch_deg: f32,
    pub distance: f32,
    pub target: [f32; 3],
    pub ghost_a_in: bool,
    pub ghost_a_star: bool,
    pub ghost_expert: bool,
    pub frames: bool,
    pub frustum: bool,
    pub gmm: bool,
}

impl Default for View3d {
    fn default() -> Self {
        View3d {
            yaw_deg: -35.0,
            pitch_deg: 30.0,
            distance: 1.6,
            target: [0.35, 0.0, 0.15],
            ghost_a_in: true,
            ghost_a_star: true,
            ghost_expert: true,
            frames: true,
            frustum: true,
            gmm: true,
        }
    }
}

/// The tabs of the right-hand side.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tab {
    Gss,
    Argn,
    Gmm,
    Teleop,
    Record,
    Timeline,
    Rerun,
}

impl Tab {
    pub const ALL: [Tab; 7] = [
        Tab::Gss,
        Tab::Argn,
        Tab::Gmm,
        Tab::Teleop,
        Tab::Record,
        Tab::Timeline,
        Tab::Rerun,
    ];
    pub fn label(self) -> &'static str {
        match self {
            Tab::Gss => "GSS",
            Tab::Argn => "ARGN",
            Tab::Gmm => "GMM",
            Tab::Teleop => "Teleop",
            Tab::Record => "Record",
            Tab::Timeline => "Timeline",
            Tab::Rerun => "Rerun",
        }
    }
}

/// Where a "go to" move goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GoTarget {
    Home,
    AIn,
    AStar,
    Expert,
}

#[derive(Debug, Clone, PartialEq)]
pub enum TeleopAction {
    Select(usize),
    JointSpeed(f64),
    CartSpeed(f64),
    ToggleGripper,
    GoTo(GoTarget),
    EStop,
    Reset,
}

#[derive(Debug, Clone, PartialEq)]
pub enum RecordAction {
    Skill(Skill),
    Object(String),
    Instruction(String),
    Path(String),
    /// Create the file and start the first episode.
    Start,
    /// -> : save the episode and start the next on a new scene.
    Next,
    /// <- : discard the episode and record it again.
    Redo,
    /// Esc: save the episode if it has a label, else drop it; close the file.
    Stop,
}

/// What the recorder worker reports.
#[derive(Debug, Clone, PartialEq)]
pub enum RecordEvent {
    Saved { index: usize },
    Discarded,
    Finished { path: PathBuf, episodes: usize },
    Error(String),
}

#[derive(Debug, Clone, PartialEq)]
pub enum TimelineAction {
    Path(String),
    Open(PathBuf),
    Episode(usize),
    Frame(usize),
    Play(bool),
    FailuresOnly(bool),
    Trial(usize),
    /// Re-run the pipeline on the selected trial's scene and compare with the stored trace.
    Rerun,
    /// Re-run the pipeline on the selected episode's observation (`None`) or one of its
    /// motion frames, with the recorded instruction, and compare with what the episode stores
    /// (its skill, object box and label).
    RerunFrame(Option<usize>),
}

/// What a timeline re-run ran on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RerunOf {
    /// An evaluation trial (its index in the file).
    Trial(usize),
    /// A recording's episode (its index in the file): the observation (`frame: None`) or one
    /// of the motion frames.
    Frame {
        episode: usize,
        frame: Option<usize>,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub enum RerunAction {
    Address(String),
    RrdPath(String),
    /// Stream the current trace to a running viewer.
    Send,
    /// Save the current trace to the `.rrd` path.
    Save,
}

/// A re-run's result: the new trace, on the observation it ran on.
pub struct Rerun {
    pub of: RerunOf,
    pub trace: Trace,
    /// The regenerated scene (evaluation trials); `None` for a recorded image, which has no
    /// scene to regenerate.
    pub scene: Option<Arc<Scene>>,
    pub observation: Arc<Observation>,
}

/// Everything that changes the state.
pub enum Action {
    Instruction(String),
    Step,
    Selector(Selector),
    VlmUrl(String),
    VlmModel(String),
    SkillsPath(String),
    LoadSkills,
    BuildQuickLibrary,
    NewScene,
    Tab(Tab),
    Layers(CameraLayers),
    View3d(View3d),
    Refine(RefineMode),
    Teleop(TeleopAction),
    /// A UI frame of `dt` seconds with these keys held.
    Tick {
        dt: f64,
        jog: Jog,
    },
    /// The window lost focus or a text field took the keyboard.
    FocusLost(&'static str),
    Record(RecordAction),
    Timeline(TimelineAction),
    Rerun(RerunAction),
    Notice(String),
    // Worker answers.
    PipelineLoaded(Result<Arc<Rgmp>, String>),
    BuildProgress(f32, String),
    StepDone(u64, Result<Box<Trace>, String>),
    RecordEvent(RecordEvent),
    TimelineLoaded(Result<Box<Opened>, String>),
    Compared(Result<Box<Rerun>, String>),
    RerunDone(Result<String, String>),
}

/// Settings that come from the command line or the instruction bar.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    pub skills_dir: String,
    pub seed: u64,
    pub selector: Selector,
    pub vlm_url: String,
    pub vlm_model: String,
    /// Where "build a quick library" writes (demos/ and skills/ under it).
    pub quick_out: PathBuf,
    /// Sizes of the quick build (defaults: `rgmp demo --quick`'s).
    pub quick_demos: usize,
    pub quick_epochs: usize,
}

/// A recording session (the file is open on the recorder thread).
pub struct Session {
    pub handle: RecorderHandle,
    pub in_episode: bool,
    pub saved: usize,
    pub discarded: usize,
    /// The episode's label: the joints when the gripper closed.
    pub label: Option<JointTarget>,
    pub stamp0: Timestamp,
    pub sim_t0: f64,
    pub next_frame: f64,
    pub joints_sent: usize,
    pub frames_sent: usize,
    pub dropped_s0: f64,
    /// The recorder's count of frame requests dropped (queue full) when the episode began.
    pub queue_dropped0: usize,
    pub scene_seed: u64,
    pub wall_t0: Instant,
}

impl Session {
    /// Achieved joint and frame rates of the episode in progress against the time the
    /// operator spent (simulated time plus the time long UI frames lost), Hz, and the frames
    /// dropped: the 30 Hz frames of that lost time plus the requests the recorder had no room
    /// for.
    pub fn rates(&self, teleop: &Teleop) -> (f64, f64, usize) {
        let t = (teleop.sim_time - self.sim_t0).max(1e-9);
        let lost = teleop.dropped_s - self.dropped_s0;
        let wall = t + lost;
        let queue = self.handle.dropped().saturating_sub(self.queue_dropped0);
        (
            self.joints_sent as f64 / wall,
            self.frames_sent as f64 / wall,
            (lost * FRAME_HZ).round() as usize + queue,
        )
    }
}

pub struct RecordUi {
    pub skill: Skill,
    pub object: String,
    pub instruction: String,
    pub path: String,
    pub session: Option<Session>,
    pub message: Option<String>,
    pub last_file: Option<(PathBuf, usize)>,
}

/// A re-run compared with what is stored, line by line: (what, stored, re-run, same).
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    pub of: RerunOf,
    pub lines: Vec<(String, String, String, bool)>,
}

/// Joint targets closer than this (every joint, degrees) count as the same in a comparison
/// with a recorded label.
pub const LABEL_TOLERANCE_DEG: f64 = 2.0;

pub struct TimelineUi {
    pub path: String,
    pub loading: bool,
    pub error: Option<String>,
    pub opened: Option<Opened>,
    pub episode: usize,
    pub frame: usize,
    pub playing: bool,
    pub play_t: f64,
    pub failures_only: bool,
    pub trial: usize,
    pub comparing: bool,
    pub comparison: Option<Comparison>,
}

pub struct RerunUi {
    pub address: String,
    pub rrd: String,
    pub busy: bool,
    pub result: Option<Result<String, String>>,
}

/// The whole app.
pub struct AppState {
    pub settings: Settings,
    pub library: Library,
    pub pipeline: Option<Arc<Rgmp>>,
    /// The skills' mixtures in end-effector space (built once per library).
    pub gmm_views: BTreeMap<Skill, GmmEeView>,
    pub robot: Arc<Robot>,
    pub scene: Arc<Scene>,
    pub world: CollisionWorld,
    pub observation: Arc<Observation>,
    /// Where the observation came from when it is not the head camera's view of `scene`: a
    /// recorded image the timeline re-ran the pipeline on. A step on it has no ground truth.
    pub observation_from: Option<String>,
    pub scene_counter: u64,
    pub instruction: String,
    pub step_id: u64,
    pub step_running: Option<Instant>,
    pub step_error: Option<String>,
    pub trace: Option<Arc<Trace>>,
    /// Bumped whenever the trace changes (views cache by it).
    pub trace_version: u64,
    /// The GMM switch: refinement re-run on the trace's a_in.
    pub refine_mode: RefineMode,
    pub refined: Option<Refinement>,
    pub layers: CameraLayers,
    pub view3d: View3d,
    pub tab: Tab,
    pub teleop: Teleop,
    pub record: RecordUi,
    pub timeline: TimelineUi,
    pub rerun: RerunUi,
    pub notices: Vec<String>,
    pub workers: Workers,
    /// Bumped whenever what the 3-D view draws changes.
    pub scene_version: u64,
    /// Bumped whenever the scene (and so the observation) is replaced.
    pub scene_id: u64,
    /// The scene the running step sees, and the one the trace was made on.
    pub step_scene_id: u64,
    pub trace_scene_id: u64,
}

/// The objects of the app's first scene.
pub const START_OBJECTS: [&str; 3] = ["fanta", "tissue", "squashed_coke"];

fn scene_for(seed: u64, objects: &[&str], robot: &Robot) -> Result<Scene, String> {
    Scene::generate(&SceneConfig::new(seed, objects), robot).map_err(|e| e.to_string())
}

impl AppState {
    /// A state with no skill library yet (call [`AppState::apply`] with `LoadSkills`).
    pub fn new(settings: Settings) -> anyhow::Result<AppState> {
        let robot = Arc::new(Robot::default_arm()?);
        let seed = settings.seed;
        let scene = scene_for(seed, &START_OBJECTS, &robot).map_err(anyhow::Error::msg)?;
        let observation = Arc::new(Observation::of_scene(&scene, &robot));
        let world = scene.collision_world();
        let teleop = Teleop::new(&robot);
        Ok(AppState {
            library: Library::Missing("no skill library loaded".into()),
            pipeline: None,
            gmm_views: BTreeMap::new(),
            world,
            scene: Arc::new(scene),
            observation,
            observation_from: None,
            robot,
            scene_counter: 0,
            instruction: "I want Fanta".into(),
            step_id: 0,
            step_running: None,
            step_error: None,
            trace: None,
            trace_version: 0,
            refine_mode: rgmp::pipeline::DEFAULT_REFINE,
            refined: None,
            layers: CameraLayers::default(),
            view3d: View3d::default(),
            tab: Tab::Gss,
            teleop,
            record: RecordUi {
                skill: Skill::SideGrasp,
                object: "fanta".into(),
                instruction: "pick up the fanta".into(),
                path: "rgmp-teleop.mcap".into(),
                session: None,
                message: None,
                last_file: None,
            },
            timeline: TimelineUi {
                path: String::new(),
                loading: false,
                error: None,
                opened: None,
                episode: 0,
                frame: 0,
                playing: false,
                play_t: 0.0,
                failures_only: false,
                trial: 0,
                comparing: false,
                comparison: None,
            },
            rerun: RerunUi {
                address: String::new(),
                rrd: "rgmp-trace.rrd".into(),
                busy: false,
                result: None,
            },
            notices: Vec::new(),
            workers: Workers::default(),
            scene_version: 0,
            scene_id: 0,
            step_scene_id: 0,
            trace_scene_id: 0,
            settings,
        })
    }

    /// Whether a worker is still busy (tests and the headless script wait on this).
    pub fn busy(&self) -> bool {
        self.workers.running() > 0
            || self
                .record
                .session
                .as_ref()
                .is_some_and(|s| s.handle.backlog() > 0)
    }

    /// Applies every answer the workers have sent; returns how many.
    pub fn poll(&mut self) -> usize {
        let actions = self.workers.drain();
        let n = actions.len();
        for a in actions {
            self.apply(a);
        }
        n
    }

    /// The refined target the views show: the GMM switch's re-refinement, else the trace's.
    pub fn a_star(&self) -> Option<JointTarget> {
        let t = self.trace.as_ref()?;
        Some(match &self.refined {
            Some(r) => JointTarget(std::array::from_fn(|i| r.refined[i])),
            None => t.a_star,
        })
    }

    /// The refinement the views show.
    pub fn refinement(&self) -> Option<&Refinement> {
        self.refined
            .as_ref()
            .or_else(|| self.trace.as_ref().map(|t| &t.refinement))
    }

    /// The expert's target of the trace, when the world knew it.
    pub fn expert(&self) -> Option<JointTarget> {
        self.trace.as_ref()?.truth.as_ref()?.expert
    }

    /// The arm at the refined target (for the 3-D view).
    pub fn a_star_poses(&self) -> Option<LinkPoses> {
        let t = self.trace.as_ref()?;
        if self.refined.is_none() {
            return Some(t.poses.a_star.clone());
        }
        let q = self.a_star()?;
        let opening = rgmp::pipeline::skill_opening(&self.robot, t.skill);
        Some(self.robot.fk(&q, opening))
    }

    fn notice(&mut self, msg: impl Into<String>) {
        let m = msg.into();
        self.notices.push(m);
        if self.notices.len() > 50 {
            self.notices.remove(0);
        }
    }

    fn set_scene(&mut self, scene: Scene) {
        self.world = scene.collision_world();
        self.observation = Arc::new(Observation::of_scene(&scene, &self.robot));
        self.observation_from = None;
        self.scene = Arc::new(scene);
        self.scene_version += 1;
        self.scene_id += 1;
    }

    /// Whether the trace was made on the observation now shown.
    pub fn trace_is_current(&self) -> bool {
        self.trace.is_some() && self.trace_scene_id == self.scene_id
    }

    /// The one place state changes.
    pub fn apply(&mut self, action: Action) {
        match action {
            Action::Instruction(s) => self.instruction = s,
            Action::Step => self.step(),
            Action::Selector(s) => {
                if s != self.settings.selector {
                    self.settings.selector = s;
                    if self.pipeline.is_some() {
                        self.load_skills();
                    }
                }
            }
            Action::VlmUrl(s) => self.settings.vlm_url = s,
            Action::VlmModel(s) => self.settings.vlm_model = s,
            Action::SkillsPath(s) => self.settings.skills_dir = s,
            Action::LoadSkills => self.load_skills(),
            Action::BuildQuickLibrary => self.build_quick(),
            Action::NewScene => {
                self.scene_counter += 1;
                let seed = self.settings.seed * 1000 + self.scene_counter;
                let pool: Vec<String> = OBJECT_NAMES.iter().map(|s| s.to_string()).collect();
                let target = START_OBJECTS[(self.scene_counter as usize) % START_OBJECTS.len()];
                let mut names = vec![target.to_string()];
                names.extend(rgmp::collect::distractors_for(
                    &rgmp::collect::Distractors::Random { pool, max: 2 },
                    target,
                    seed,
                ));
                let refs: Vec<&str> = names.iter().map(String::as_str).collect();
                match scene_for(seed, &refs, &self.robot) {
                    Ok(s) => {
                        self.set_scene(s);
                        self.notice(format!("new scene (seed {seed}): {}", names.join(", ")));
                    }
                    Err(e) => self.notice(format!("new scene failed: {e}")),
                }
            }
            Action::Tab(t) => self.tab = t,
            Action::Layers(l) => self.layers = l,
            Action::View3d(v) => self.view3d = v,
            Action::Refine(mode) => {
                self.refine_mode = mode;
                self.rerefine();
            }
            Action::Teleop(a) => self.teleop_action(a),
            Action::Tick { dt, jog } => self.tick(dt, jog),
            Action::FocusLost(why) => self.teleop.halt(why),
            Action::Record(a) => self.record_action(a),
            Action::Timeline(a) => self.timeline_action(a),
            Action::Rerun(a) => self.rerun_action(a),
            Action::Notice(m) => self.notice(m),
            Action::PipelineLoaded(r) => match r {
                Ok(p) => {
                    let skills: Vec<Skill> = p.skills.skills().collect();
                    self.gmm_views = skills
                        .iter()
                        .filter_map(|s| Some((*s, p.skills.get(*s).ok()?.ee_view(&p.robot))))
                        .collect();
                    self.library = Library::Ready {
                        root: p.skills.root().to_path_buf(),
                        skills,
                    };
                    self.pipeline = Some(p);
                    self.scene_version += 1;
                }
                Err(e) => {
                    self.library = Library::Failed(e.clone());
                    self.notice(e);
                }
            },
            Action::BuildProgress(fraction, what) => {
                self.library = Library::Building { fraction, what }
            }
            Action::StepDone(id, r) => {
                if id != self.step_id {
                    return; // an older step finished after a newer one started
                }
                self.step_running = None;
                match r {
                    Ok(t) => {
                        self.trace = Some(Arc::from(t));
                        self.trace_version += 1;
                        self.trace_scene_id = self.step_scene_id;
                        self.scene_version += 1;
                        self.step_error = None;
                        self.rerefine();
                    }
                    Err(e) => self.step_error = Some(e),
                }
            }
            Action::RecordEvent(e) => self.record_event(e),
            Action::TimelineLoaded(r) => {
                self.timeline.loading = false;
                match r {
                    Ok(o) => {
                        self.timeline.error = None;
                        self.timeline.episode = 0;
                        self.timeline.frame = 0;
                        self.timeline.trial = 0;
                        self.timeline.comparison = None;
                        self.timeline.opened = Some(*o);
                    }
                    Err(e) => {
                        self.notice(format!("timeline: {e}"));
                        self.timeline.error = Some(e);
                    }
                }
            }
            Action::Compared(r) => {
                self.timeline.comparing = false;
                match r {
                    Ok(run) => self.compared(*run),
                    Err(e) => self.timeline.error = Some(e),
                }
            }
            Action::RerunDone(r) => {
                self.rerun.busy = false;
                self.rerun.result = Some(r);
            }
        }
    }

    fn load_skills(&mut self) {
        let dir = PathBuf::from(self.settings.skills_dir.trim());
        if self.settings.skills_dir.trim().is_empty() {
            self.library = Library::Missing("no skill library folder given".into());
            return;
        }
        self.library = Library::Loading(dir.clone());
        let selector = self.settings.selector;
        let (url, model) = (
            self.settings.vlm_url.clone(),
            self.settings.vlm_model.clone(),
        );
        self.workers.spawn("load-skills", move || {
            Action::PipelineLoaded(load_pipeline(&dir, selector, &url, &model))
        });
    }

    fn build_quick(&mut self) {
        if matches!(self.library, Library::Building { .. }) {
            return;
        }
        let out = self.settings.quick_out.clone();
        let mut cfg = LibraryBuild::quick(&out, self.settings.seed);
        cfg.demos_per_skill = self.settings.quick_demos;
        cfg.epochs = self.settings.quick_epochs;
        self.library = Library::Building {
            fraction: 0.0,
            what: "starting".into(),
        };
        let skills_dir = out.join("skills");
        self.settings.skills_dir = skills_dir.display().to_string();
        let tx = self.workers.sender();
        let waker = self.workers.waker();
        let selector = self.settings.selector;
        let (url, model) = (
            self.settings.vlm_url.clone(),
            self.settings.vlm_model.clone(),
        );
        self.workers.spawn("build-skills", move || {
            let robot = match Robot::default_arm() {
                Ok(r) => r,
                Err(e) => return Action::PipelineLoaded(Err(e.to_string())),
            };
            let gss = Gss::offline();
            let built = build_library(&cfg, &robot, &gss, &skills_dir, |p| {
                let what = match &p {
                    rgmp::library::BuildProgress::Collecting { skill, done, total } => {
                        format!("collecting {skill}: {done}/{total}")
                    }
                    rgmp::library::BuildProgress::Training { skill, demos } => {
                        format!("training {skill} on {demos} demonstrations")
                    }
                    rgmp::library::BuildProgress::Skipped { skill, what } => {
                        format!("{skill}: skipped {what}")
                    }
                };
                let _ = tx.send(Action::BuildProgress(p.fraction(), what));
                if let Some(w) = &waker {
                    w.request_repaint();
                }
            });
            let result = built
                .map_err(|e| format!("building the quick library: {e}"))
                .and_then(|(library, _)| {
                    library
                        .save(&skills_dir)
                        .map_err(|e| format!("saving {}: {e}", skills_dir.display()))?;
                    Ok(library)
                })
                .and_then(|library| pipeline(library, selector, &url, &model));
            Action::PipelineLoaded(result)
        });
    }

    fn step(&mut self) {
        let Some(p) = self.pipeline.clone() else {
            self.step_error = Some(match &self.library {
                Library::Missing(m) | Library::Failed(m) => format!("no skill library: {m}"),
                _ => "the skill library is not loaded yet".into(),
            });
            return;
        };
        self.teleop.halt("a step started");
        self.step_id += 1;
        let id = self.step_id;
        self.step_running = Some(Instant::now());
        self.step_scene_id = self.scene_id;
        let instruction = self.instruction.clone();
        let scene = Arc::clone(&self.scene);
        let obs = Arc::clone(&self.observation);
        // A recorded image is not a view of the app's scene: the world has no answer for it.
        let scored = self.observation_from.is_none();
        self.workers.spawn("step", move || {
            // The world's answer for the object the instruction names, when it is on the table.
            let object = parse_instruction(&instruction)
                .entry
                .filter(|_| scored)
                .and_then(|name| scene.find(name));
            let truth = object.map(|object| GroundTruth {
                scene: &scene,
                object,
            });
            let r = p
                .step_with_truth(&instruction, &obs, truth)
                .map(Box::new)
                .map_err(|e| e.to_string());
            Action::StepDone(id, r)
        });
    }

    /// The GMM switch: refinement of the trace's a_in re-run through core's API.
    fn rerefine(&mut self) {
        self.refined = None;
        let (Some(t), Some(p)) = (&self.trace, &self.pipeline) else {
            return;
        };
        if t.refinement.mode == self.refine_mode {
            return;
        }
        match p
            .skills
            .get(t.skill)
            .and_then(|m| m.refine(&t.a_in, self.refine_mode))
        {
            Ok(r) => self.refined = Some(r),
            Err(e) => self.step_error = Some(format!("refinement: {e}")),
        }
    }

    fn teleop_action(&mut self, a: TeleopAction) {
        match a {
            TeleopAction::Select(i) => self.teleop.selected = i.min(5),
            TeleopAction::JointSpeed(v) => self.teleop.joint_speed_deg_s = v.clamp(1.0, 90.0),
            TeleopAction::CartSpeed(v) => self.teleop.cart_speed_mm_s = v.clamp(5.0, 250.0),
            TeleopAction::ToggleGripper => {
                let closing = !self.teleop.gripper_closed();
                self.teleop.set_gripper(closing);
                self.scene_version += 1;
                if closing && !self.teleop.estop {
                    if let Some(s) = self.record.session.as_mut().filter(|s| s.in_episode) {
                        s.label = Some(self.teleop.joints);
                        self.record.message = Some("label taken (gripper closed)".into());
                    }
                }
            }
            TeleopAction::GoTo(target) => {
                let q = match target {
                    GoTarget::Home => Some(self.robot.home()),
                    GoTarget::AIn => self.trace.as_ref().map(|t| t.a_in),
                    GoTarget::AStar => self.a_star(),
                    GoTarget::Expert => self.expert(),
                };
                match q {
                    Some(q) => {
                        let name = format!("{target:?}");
                        self.teleop.go_to(&self.robot, &name, &q)
                    }
                    None => self.teleop.message = Some(format!("no {target:?} target: step first")),
                }
            }
            TeleopAction::EStop => self.teleop.stop(),
            TeleopAction::Reset => self.teleop.reset(),
        }
    }

    fn tick(&mut self, dt: f64, jog: Jog) {
        if let Some(t) = self.timeline_frames() {
            if self.timeline.playing && t > 0 {
                self.timeline.play_t += dt;
                self.timeline.frame = ((self.timeline.play_t * FRAME_HZ) as usize) % t;
            }
        }
        let grasped = self
            .record
            .session
            .as_ref()
            .filter(|s| s.in_episode)
            .map(|_| 0);
        let before = (self.teleop.joints, self.teleop.opening);
        let samples = self
            .teleop
            .advance(dt, jog, &self.robot, &self.world, grasped);
        if (self.teleop.joints, self.teleop.opening) != before {
            self.scene_version += 1;
        }
        let Some(s) = self.record.session.as_mut().filter(|s| s.in_episode) else {
            return;
        };
        for x in samples {
            let stamp = s.stamp0.add_secs(x.t - s.sim_t0);
            s.handle.send(RecMsg::Joint(JointSample {
                stamp,
                position: x.position.0,
                velocity: x.velocity,
            }));
            s.joints_sent += 1;
            while x.t - s.sim_t0 + 1e-9 >= s.next_frame {
                // The arm at the frame's instant, between this tick and the one before.
                let back = (x.t - s.sim_t0 - s.next_frame).clamp(0.0, crate::teleop::TICK_S);
                let joints = JointTarget(std::array::from_fn(|i| {
                    x.position.0[i] - x.velocity[i] * back
                }));
                let queued = s.handle.send(RecMsg::Frame {
                    stamp: s.stamp0.add_secs(s.next_frame),
                    joints,
                    opening: x.opening,
                });
                s.frames_sent += queued as usize;
                s.next_frame += 1.0 / FRAME_HZ;
            }
        }
    }

    fn timeline_frames(&self) -> Option<usize> {
        match &self.timeline.opened {
            Some(Opened::Recording { episodes, .. }) => episodes
                .get(self.timeline.episode)
                .map(|e| e.episode.frames.len()),
            _ => None,
        }
    }

    fn begin_episode(&mut self, new_scene: bool) {
        let skill = self.record.skill;
        let object = self.record.object.clone();
        let Some(s) = self.record.session.as_mut() else {
            return;
        };
        if new_scene || s.scene_seed == 0 {
            s.scene_seed = self.settings.seed * 100_000 + 50_000 + (s.saved + s.discarded) as u64;
            let mut names = vec![object.clone()];
            names.extend(rgmp::collect::distractors_for(
                &rgmp::collect::Distractors::Random {
                    pool: OBJECT_NAMES.iter().map(|s| s.to_string()).collect(),
                    max: 2,
                },
                &object,
                s.scene_seed,
            ));
            let refs: Vec<&str> = names.iter().map(String::as_str).collect();
            match scene_for(s.scene_seed, &refs, &self.robot) {
                Ok(scene) => self.set_scene(scene),
                Err(e) => {
                    self.record.message = Some(format!("scene for {object}: {e}"));
                    return;
                }
            }
        }
        let s = self.record.session.as_mut().expect("checked above");
        // Every episode starts from home, as the scripted demonstrations do.
        self.teleop.path = None;
        self.teleop.joints = self.robot.home();
        self.teleop.set_gripper(false);
        let mut meta = EpisodeMeta::new(skill, self.record.instruction.clone());
        meta.object = Some(object);
        meta.box_px = self.scene.objects.first().map(|o| o.bbox_px);
        meta.scene_seed = Some(s.scene_seed);
        // The calibration a user would have: the nominal head camera, not the scene's shaken
        // one (its mounting error is in the images, as on a real robot).
        let k = self.scene.camera.intrinsics;
        meta.provenance = Provenance::current(
            Some(rgmp::scene::Camera::head(k.width, k.height)),
            Some(self.robot.urdf_text().as_bytes()),
        );
        let stamp0 = Timestamp::now();
        s.handle.send(RecMsg::Begin {
            meta: Box::new(meta),
            stamp: stamp0,
            scene: Arc::clone(&self.scene),
            joints: self.teleop.joints,
            opening: self.teleop.opening,
        });
        s.in_episode = true;
        s.label = None;
        s.stamp0 = stamp0;
        s.sim_t0 = self.teleop.sim_time;
        s.next_frame = 1.0 / FRAME_HZ;
        s.joints_sent = 0;
        s.frames_sent = 0;
        s.dropped_s0 = self.teleop.dropped_s;
        s.queue_dropped0 = s.handle.dropped();
        s.wall_t0 = Instant::now();
        self.record.message = Some(format!(
            "recording episode {}: jog to the grasp, close the gripper (G), then -> to save",
            s.saved
        ));
    }

    fn record_action(&mut self, a: RecordAction) {
        match a {
            RecordAction::Skill(s) => self.record.skill = s,
            RecordAction::Object(o) => {
                self.record.instruction = rgmp::collect::instruction_for(&o);
                if let Some(e) = rgmp::scene::catalog::entry(&o) {
                    self.record.skill = e.skill;
                }
                self.record.object = o;
            }
            RecordAction::Instruction(s) => self.record.instruction = s,
            RecordAction::Path(p) => self.record.path = p,
            RecordAction::Start => {
                if self.record.session.is_some() {
                    return;
                }
                let path = PathBuf::from(self.record.path.trim());
                match RecorderHandle::start(
                    &path,
                    Arc::clone(&self.robot),
                    self.workers.sender(),
                    self.workers.waker(),
                ) {
                    Ok(handle) => {
                        self.record.session = Some(Session {
                            handle,
                            in_episode: false,
                            saved: 0,
                            discarded: 0,
                            label: None,
                            stamp0: Timestamp::now(),
                            sim_t0: 0.0,
                            next_frame: 0.0,
                            joints_sent: 0,
                            frames_sent: 0,
                            dropped_s0: 0.0,
                            queue_dropped0: 0,
                            scene_seed: 0,
                            wall_t0: Instant::now(),
                        });
                        self.begin_episode(true);
                    }
                    Err(e) => self.record.message = Some(e),
                }
            }
            RecordAction::Next => {
                let Some(s) = self.record.session.as_mut() else {
                    self.record.message = Some("start a recording first".into());
                    return;
                };
                if s.in_episode {
                    let Some(label) = s.label else {
                        self.record.message = Some(
                            "not saved: close the gripper (G) at the grasp first; the label is \
                             the joints at that moment"
                                .into(),
                        );
                        return;
                    };
                    s.handle.send(RecMsg::End { label });
                    s.in_episode = false;
                    s.saved += 1;
                }
                self.begin_episode(true);
            }
            RecordAction::Redo => {
                let Some(s) = self.record.session.as_mut() else {
                    return;
                };
                if s.in_episode {
                    s.handle.send(RecMsg::Discard);
                    s.in_episode = false;
                    s.discarded += 1;
                }
                self.begin_episode(false);
            }
            RecordAction::Stop => {
                let Some(mut s) = self.record.session.take() else {
                    return;
                };
                if s.in_episode {
                    match s.label {
                        Some(label) => {
                            s.handle.send(RecMsg::End { label });
                            s.saved += 1;
                        }
                        None => {
                            s.handle.send(RecMsg::Discard);
                        }
                    }
                }
                s.handle.send(RecMsg::Finish);
                self.record.message = Some(format!(
                    "stopping: {} episode(s) in {}",
                    s.saved,
                    s.handle.path.display()
                ));
                self.record.last_file = Some((s.handle.path.clone(), s.saved));
            }
        }
    }

    fn record_event(&mut self, e: RecordEvent) {
        match e {
            RecordEvent::Saved { index } => {
                self.record.message = Some(format!("episode {index} saved"));
            }
            RecordEvent::Discarded => {}
            RecordEvent::Finished { path, episodes } => {
                self.record.message = Some(format!(
                    "{}: {episodes} episode(s), finished",
                    path.display()
                ));
                self.record.last_file = Some((path, episodes));
            }
            RecordEvent::Error(m) => {
                if let Some(s) = self.record.session.as_mut() {
                    s.in_episode = false;
                }
                self.notice(format!("recording: {m}"));
                self.record.message = Some(m);
            }
        }
    }

    fn timeline_action(&mut self, a: TimelineAction) {
        let tl = &mut self.timeline;
        match a {
            TimelineAction::Path(p) => tl.path = p,
            TimelineAction::Open(path) => {
                tl.loading = true;
                tl.error = None;
                tl.path = path.display().to_string();
                self.workers.spawn("open", move || {
                    Action::TimelineLoaded(timeline::open(&path).map(Box::new))
                });
            }
            TimelineAction::Episode(i) => {
                tl.episode = i;
                tl.frame = 0;
                tl.play_t = 0.0;
            }
            TimelineAction::Frame(f) => {
                tl.frame = f;
                tl.play_t = f as f64 / FRAME_HZ;
            }
            TimelineAction::Play(p) => tl.playing = p,
            TimelineAction::FailuresOnly(f) => tl.failures_only = f,
            TimelineAction::Trial(t) => {
                tl.trial = t;
                tl.comparison = None;
            }
            TimelineAction::Rerun => self.rerun_trial(),
            TimelineAction::RerunFrame(frame) => self.rerun_frame(frame),
        }
    }

    fn rerun_trial(&mut self) {
        let Some(p) = self.pipeline.clone() else {
            self.timeline.error = Some("load a skill library to re-run trials".into());
            return;
        };
        let Some(Opened::Eval { lines, .. }) = &self.timeline.opened else {
            return;
        };
        let trial = self.timeline.trial;
        let Some(line) = lines.get(trial).cloned() else {
            return;
        };
        self.timeline.comparing = true;
        self.workers.spawn("rerun-trial", move || {
            let t = &line.trial;
            let [w, h] = line.image_size.unwrap_or([640, 480]);
            let mut names = vec![t.object.as_str()];
            names.extend(t.distractors.iter().map(String::as_str));
            let scene = match Scene::generate(
                &SceneConfig::new(t.scene_seed, &names).with_size(w, h),
                &p.robot,
            ) {
                Ok(s) => s,
                Err(e) => return Action::Compared(Err(format!("scene {}: {e}", t.scene_seed))),
            };
            let obs = Observation::of_scene(&scene, &p.robot);
            let truth = GroundTruth {
                scene: &scene,
                object: 0,
            };
            match p.step_with_truth(&t.instruction, &obs, Some(truth)) {
                Ok(trace) => Action::Compared(Ok(Box::new(Rerun {
                    of: RerunOf::Trial(trial),
                    trace,
                    scene: Some(Arc::new(scene)),
                    observation: Arc::new(obs),
                }))),
                Err(e) => Action::Compared(Err(format!("re-run of trial {}: {e}", t.trial))),
            }
        });
    }

    /// Re-runs the pipeline on a recorded image of the selected episode (its observation, or
    /// motion frame `frame`) with the recorded instruction, on a worker.
    fn rerun_frame(&mut self, frame: Option<usize>) {
        let Some(p) = self.pipeline.clone() else {
            self.timeline.error = Some("load a skill library to re-run recorded frames".into());
            return;
        };
        let Some(Opened::Recording { episodes, .. }) = &self.timeline.opened else {
            return;
        };
        let episode = self.timeline.episode;
        let Some(ep) = episodes.get(episode) else {
            return;
        };
        let obs = match recorded_observation(&ep.episode, frame) {
            Ok(o) => o,
            Err(e) => {
                self.timeline.error = Some(e);
                return;
            }
        };
        let instruction = ep.episode.meta.instruction.clone();
        let index = ep.index;
        self.timeline.comparing = true;
        self.timeline.error = None;
        self.workers
            .spawn("rerun-frame", move || match p.step(&instruction, &obs) {
                Ok(trace) => Action::Compared(Ok(Box::new(Rerun {
                    of: RerunOf::Frame { episode, frame },
                    trace,
                    scene: None,
                    observation: Arc::new(obs),
                }))),
                Err(e) => Action::Compared(Err(format!(
                    "re-run of episode #{index} {}: {e}",
                    frame.map_or("observation".to_string(), |f| format!("frame {f}"))
                ))),
            });
    }

    fn compared(&mut self, run: Rerun) {
        let lines = match run.of {
            RerunOf::Trial(trial) => {
                let Some(Opened::Eval { lines, .. }) = &self.timeline.opened else {
                    return;
                };
                let Some(line) = lines.get(trial) else {
                    return;
                };
                compare_trial(line, &run.trace)
            }
            RerunOf::Frame { episode, frame } => {
                let Some(Opened::Recording { episodes, .. }) = &self.timeline.opened else {
                    return;
                };
                let Some(ep) = episodes.get(episode) else {
                    return;
                };
                compare_episode(&ep.episode, frame, &run.trace, &self.robot)
            }
        };
        self.timeline.comparison = Some(Comparison { of: run.of, lines });
        match run.scene {
            Some(scene) => {
                self.world = scene.collision_world();
                self.scene = scene;
                self.observation_from = None;
            }
            None => {
                // A recorded image: it becomes what the camera shows (and what a step sees),
                // the arm keeps teleoperating in the app's own scene.
                let Opened::Recording { path, episodes } =
                    self.timeline.opened.as_ref().expect("matched above")
                else {
                    unreachable!("a frame re-run compares with a recording")
                };
                let index = episodes.get(self.timeline.episode).map_or(0, |e| e.index);
                self.observation_from = Some(format!(
                    "{} episode #{index} {}",
                    path.display(),
                    match run.of {
                        RerunOf::Frame { frame: Some(f), .. } => format!("frame {f}"),
                        _ => "observation".into(),
                    }
                ));
            }
        }
        self.observation = run.observation;
        self.scene_id += 1;
        self.trace_scene_id = self.scene_id;
        self.instruction = run.trace.instruction.clone();
        self.trace = Some(Arc::new(run.trace));
        self.trace_version += 1;
        self.scene_version += 1;
        self.rerefine();
    }

    fn rerun_action(&mut self, a: RerunAction) {
        match a {
            RerunAction::Address(s) => self.rerun.address = s,
            RerunAction::RrdPath(s) => self.rerun.rrd = s,
            RerunAction::Send | RerunAction::Save => {
                let (Some(p), Some(t)) = (self.pipeline.clone(), self.trace.clone()) else {
                    self.rerun.result = Some(Err("step first: there is no trace to send".into()));
                    return;
                };
                let save = matches!(a, RerunAction::Save);
                let rrd = PathBuf::from(self.rerun.rrd.trim());
                let address = self.rerun.address.trim().to_string();
                self.rerun.busy = true;
                self.workers.spawn("rerun", move || {
                    let sink = if save {
                        rgmp_rerun::sink(Some(&rrd), None)
                    } else {
                        rgmp_rerun::sink(None, Some(&address))
                    };
                    let r = rgmp_rerun::TraceLogger::new(sink, &p.skills, &p.robot)
                        .and_then(|l| {
                            l.log_trace(0, t);
                            l.finish()
                        })
                        .map(|_| {
                            if save {
                                format!("saved {}", rrd.display())
                            } else if address.is_empty() {
                                "sent to the viewer at the default address".to_string()
                            } else {
                                format!("sent to {address}")
                            }
                        })
                        .map_err(|e| e.to_string());
                    Action::RerunDone(r)
                });
            }
        }
    }
}

/// The pipeline over a library folder with the chosen selector.
pub fn load_pipeline(
    dir: &Path,
    selector: Selector,
    url: &str,
    model: &str,
) -> Result<Arc<Rgmp>, String> {
    let library = SkillLibrary::load(dir).map_err(|e| format!("skill library: {e}"))?;
    pipeline(library, selector, url, model)
}

fn pipeline(
    library: SkillLibrary,
    selector: Selector,
    url: &str,
    model: &str,
) -> Result<Arc<Rgmp>, String> {
    let gss = match selector {
        Selector::Rules => Gss::offline(),
        Selector::Names => Gss::offline().with_selector(NamesOnlySelector),
        Selector::Vlm => {
            let client = |what: &str| {
                VlmClient::new(VlmConfig::new(url, model))
                    .map_err(|e| format!("VLM {what} at {url:?}: {e}"))
            };
            Gss::offline()
                .with_grounder(VlmGrounder {
                    client: client("grounder")?,
                })
                .with_selector(VlmSkillSelector {
                    client: client("selector")?,
                })
        }
    };
    let robot = Robot::default_arm().map_err(|e| e.to_string())?;
    let mut rgmp = Rgmp::new(gss, library, robot);
    rgmp.config.refine = rgmp::pipeline::DEFAULT_REFINE;
    Ok(Arc::new(rgmp))
}

fn deg_list(q: &JointTarget) -> String {
    q.to_degrees()
        .iter()
        .map(|v| format!("{v:.1}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// An evaluation trial's stored outcome and trace against a re-run's.
fn compare_trial(line: &timeline::EvalLine, new: &Trace) -> Vec<(String, String, String, bool)> {
    let mut rows = Vec::new();
    let mut row = |what: &str, a: String, b: String| {
        let same = a == b;
        rows.push((what.to_string(), a, b, same));
    };
    let ok = new
        .truth
        .as_ref()
        .is_some_and(|t| t.execution.success && new.skill == line.trial.expected_skill);
    row("success", line.ok().to_string(), ok.to_string());
    if let Some(old) = &line.trace {
        row("skill", old.skill.to_string(), new.skill.to_string());
        row(
            "target",
            old.gss.target.label.clone(),
            new.gss.target.label.clone(),
        );
        row(
            "target box IoU (stored vs re-run)",
            "1.00".into(),
            format!(
                "{:.2}",
                box_iou(&old.gss.target.bbox_px, &new.gss.target.bbox_px)
            ),
        );
        row("a_in (deg)", deg_list(&old.a_in), deg_list(&new.a_in));
        row("a* (deg)", deg_list(&old.a_star), deg_list(&new.a_star));
        row(
            "component",
            old.refinement.component.to_string(),
            new.refinement.component.to_string(),
        );
    } else {
        row("trace", "none (the step failed)".into(), "present".into());
    }
    rows
}

/// A recorded episode (skill, object, box, label = the joint target) against a re-run on one
/// of its images. Joint rows count as the same within [`LABEL_TOLERANCE_DEG`] on every joint.
pub fn compare_episode(
    ep: &rgmp::record::Episode,
    frame: Option<usize>,
    new: &Trace,
    robot: &Robot,
) -> Vec<(String, String, String, bool)> {
    let mut rows: Vec<(String, String, String, bool)> = Vec::new();
    let exact = |what: &str, a: String, b: String| {
        let same = a == b;
        (what.to_string(), a, b, same)
    };
    let m = &ep.meta;
    rows.push(exact(
        "input",
        "observation (before the motion)".into(),
        match frame {
            None => "observation".into(),
            Some(f) => format!("motion frame {f}"),
        },
    ));
    rows.push(exact("skill", m.skill.to_string(), new.skill.to_string()));
    if let Some(o) = &m.object {
        rows.push(exact("target", o.clone(), new.gss.target.label.clone()));
    }
    if let Some(b) = m.box_px {
        // The stored box is in the observation's pixels; a motion frame may be smaller.
        let (w, h) = new.image.dimensions();
        let (sx, sy) = (
            w as f64 / ep.rgb.width().max(1) as f64,
            h as f64 / ep.rgb.height().max(1) as f64,
        );
        let scaled = [b[0] * sx, b[1] * sy, b[2] * sx, b[3] * sy];
        let iou = box_iou(&scaled, &new.gss.target.bbox_px);
        rows.push((
            "target box IoU (stored vs re-run)".into(),
            "1.00".into(),
            format!("{iou:.2}"),
            iou >= 0.5,
        ));
    }
    let label = ep.label;
    for (what, q) in [
        ("label vs a_in (deg)", new.a_in),
        ("label vs a* (deg)", new.a_star),
    ] {
        let err = label.max_abs_diff(&q).to_degrees();
        rows.push((
            what.into(),
            deg_list(&label),
            format!("{} (max |Δ| {err:.1}°)", deg_list(&q)),
            err <= LABEL_TOLERANCE_DEG,
        ));
    }
    let a: [f64; 3] = robot.tcp(&label).translation.vector.into();
    let b = new.tcp_a_star;
    let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
    rows.push((
        "TCP at label vs at a* (mm)".into(),
        "0.0".into(),
        format!("{:.1}", d * 1e3),
        d <= 0.01,
    ));
    rows
}

/// The observation a recorded episode stores (`frame: None`: the image taken before the
/// motion, with its depth) or motion frame `frame` (no depth), with the recorded calibration
/// (the nominal head camera when the file has none) at the image's size.
pub fn recorded_observation(
    ep: &rgmp::record::Episode,
    frame: Option<usize>,
) -> Result<Observation, String> {
    let (rgb, depth) = match frame {
        None => (
            ep.rgb.clone(),
            ep.depth.as_ref().map(|d| d.as_raw().clone()),
        ),
        Some(f) => {
            let fr = ep.frames.get(f).ok_or_else(|| {
                format!(
                    "episode has {} motion frame(s), no frame {f}",
                    ep.frames.len()
                )
            })?;
            (fr.rgb.clone(), None)
        }
    };
    let (w, h) = rgb.dimensions();
    if w == 0 || h == 0 {
        return Err("the recorded image is empty".into());
    }
    let mut camera = ep
        .meta
        .provenance
        .camera
        .unwrap_or_else(|| rgmp::scene::Camera::head(w, h));
    if (camera.intrinsics.width, camera.intrinsics.height) != (w, h) {
        camera.intrinsics = camera.intrinsics.resized(w, h);
    }
    Ok(Observation { rgb, depth, camera })
}
