//! The recorder: a two-stage pipeline off the UI thread around a `core::record::Recorder`.
//!
//! The UI sends everything (episode begin/end, 100 Hz joint samples, 30 Hz frame requests on
//! the simulated clock, each a snapshot of the arm at that instant) into one ordered queue and
//! never waits. The *frames* stage renders each requested frame from the head camera with the
//! arm at the requested joints (at the scene's own size, 640×480 like `rgmp collect`'s
//! observations) and passes it on; the *writer* stage encodes the PNGs, keeps the episode and
//! writes it durably when it ends (the same crash-safe path as `rgmp collect`). Both stages run
//! below the UI thread's priority, so a busy recorder never stalls the UI or the simulated
//! clock. Frame requests are bounded ([`FRAME_QUEUE`]): when the recorder falls that far
//! behind, a request is dropped (and counted) rather than queued; joint samples and episode
//! messages are never dropped.

use crate::state::{Action, RecordEvent};
use rgmp::record::{DepthImage, EpisodeMeta, JointSample, Recorder, Timestamp};
use rgmp::robot::Robot;
use rgmp::scene::{render::Background, Scene};
use rgmp::JointTarget;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{channel, sync_channel, Receiver, Sender, SyncSender};
use std::sync::Arc;

/// Image frames per second recorded during an episode.
pub const FRAME_HZ: f64 = 30.0;
/// Frame requests the recorder may have in hand (requested, not yet written): one second.
pub const FRAME_QUEUE: usize = 30;
/// How much lower than the UI thread the recorder's threads run (Unix nice increment).
const NICE: i32 = 10;

/// What the UI tells the recorder.
pub enum RecMsg {
    Begin {
        meta: Box<EpisodeMeta>,
        stamp: Timestamp,
        scene: Arc<Scene>,
        joints: JointTarget,
        opening: f64,
    },
    Joint(JointSample),
    Frame {
        stamp: Timestamp,
        joints: JointTarget,
        opening: f64,
    },
    End {
        label: JointTarget,
    },
    Discard,
    Finish,
}

/// What the frames stage passes to the writer (in the UI's order).
enum Rendered {
    Begin {
        meta: Box<EpisodeMeta>,
        stamp: Timestamp,
        rgb: image::RgbImage,
        depth: Option<DepthImage>,
    },
    Joint(JointSample),
    Frame {
        stamp: Timestamp,
        rgb: image::RgbImage,
    },
    /// A frame request with no episode to render it in (after an error).
    Skipped,
    End {
        label: JointTarget,
    },
    Discard,
}

/// The UI's handle on the recorder.
pub struct RecorderHandle {
    tx: Sender<RecMsg>,
    /// Frame requests not written yet.
    pub backlog: Arc<AtomicUsize>,
    /// Largest backlog seen.
    pub max_backlog: Arc<AtomicUsize>,
    /// Frame requests dropped because [`FRAME_QUEUE`] were in hand.
    pub dropped: Arc<AtomicUsize>,
    pub path: PathBuf,
}

/// Lowers the calling thread's priority (Linux: nice is per thread). Best effort.
fn lower_priority() {
    #[cfg(unix)]
    {
        // SAFETY: setpriority only reads its integer arguments; 0 is the calling thread.
        let _ = unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, NICE) };
    }
}

impl RecorderHandle {
    /// Creates the file (never overwriting one) and starts the two stages.
    pub fn start(
        path: &Path,
        robot: Arc<Robot>,
        reply: Sender<Action>,
        waker: Option<egui::Context>,
    ) -> Result<RecorderHandle, String> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        }
        let rec = Recorder::create(path).map_err(|e| e.to_string())?;
        let (tx, rx) = channel::<RecMsg>();
        // Between the stages: a few rendered frames; the frames stage waits when it is full.
        let (rtx, rrx) = sync_channel::<Rendered>(4);
        let backlog = Arc::new(AtomicUsize::new(0));
        let pool = rayon::ThreadPoolBuilder::new()
            .thread_name(|i| format!("rgmp-frames-{i}"))
            .start_handler(|_| lower_priority())
            .build()
            .map_err(|e| format!("could not start the frame renderer: {e}"))?;
        std::thread::Builder::new()
            .name("rgmp-frames".into())
            .spawn(move || {
                lower_priority();
                pool.install(|| frames_stage(rx, rtx, &robot));
            })
            .map_err(|e| format!("could not start the frame renderer: {e}"))?;
        let bl = Arc::clone(&backlog);
        let path_buf = path.to_path_buf();
        let send = move |e: RecordEvent| {
            let _ = reply.send(Action::RecordEvent(e));
            if let Some(w) = &waker {
                w.request_repaint();
            }
        };
        std::thread::Builder::new()
            .name("rgmp-recorder".into())
            .spawn(move || {
                lower_priority();
                writer_stage(rec, rrx, &bl, &path_buf, send)
            })
            .map_err(|e| format!("could not start the recorder thread: {e}"))?;
        Ok(RecorderHandle {
            tx,
            backlog,
            max_backlog: Arc::new(AtomicUsize::new(0)),
            dropped: Arc::new(AtomicUsize::new(0)),
            path: path.to_path_buf(),
        })
    }

    /// Sends a message without waiting. A frame request counts into the backlog, or is
    /// dropped (returns `false`) when [`FRAME_QUEUE`] are in hand.
    pub fn send(&self, msg: RecMsg) -> bool {
        if matches!(msg, RecMsg::Frame { .. }) {
            let n = self.backlog.fetch_add(1, Ordering::SeqCst) + 1;
            if n > FRAME_QUEUE {
                self.backlog.fetch_sub(1, Ordering::SeqCst);
                self.dropped.fetch_add(1, Ordering::SeqCst);
                return false;
            }
            self.max_backlog.fetch_max(n, Ordering::SeqCst);
        }
        let _ = self.tx.send(msg);
        true
    }

    pub fn backlog(&self) -> usize {
        self.backlog.load(Ordering::SeqCst)
    }

    pub fn dropped(&self) -> usize {
        self.dropped.load(Ordering::SeqCst)
    }
}

/// Renders what needs rendering, in order; ends when the UI finishes or goes away. An
/// episode's scene is rendered once without the arm; its frames re-render only the tiles the
/// arm reaches (the same pixels as a full render, a fraction of the work).
fn frames_stage(rx: Receiver<RecMsg>, tx: SyncSender<Rendered>, robot: &Robot) {
    let mut background: Option<Background> = None;
    for msg in rx {
        let out = match msg {
            RecMsg::Begin {
                meta,
                stamp,
                scene: s,
                joints,
                opening,
            } => {
                let bg = Background::new(s, robot, Vec::new());
                let frame = bg.render(robot, joints, opening);
                let depth = DepthImage::from_raw(frame.width(), frame.height(), frame.depth);
                background = Some(bg);
                Rendered::Begin {
                    meta,
                    stamp,
                    rgb: frame.rgb,
                    depth,
                }
            }
            RecMsg::Joint(j) => Rendered::Joint(j),
            RecMsg::Frame {
                stamp,
                joints,
                opening,
            } => match &background {
                Some(bg) => Rendered::Frame {
                    stamp,
                    rgb: bg.render(robot, joints, opening).rgb,
                },
                None => Rendered::Skipped,
            },
            RecMsg::End { label } => {
                background = None;
                Rendered::End { label }
            }
            RecMsg::Discard => {
                background = None;
                Rendered::Discard
            }
            RecMsg::Finish => break,
        };
        if tx.send(out).is_err() {
            break;
        }
    }
    // Dropping `tx` tells the writer to finish the file.
}

/// Encodes, keeps and writes the episodes; finishes the file when the frames stage ends.
fn writer_stage(
    mut rec: Recorder,
    rx: Receiver<Rendered>,
    backlog: &AtomicUsize,
    path: &Path,
    send: impl Fn(RecordEvent),
) {
    let mut failed = false;
    for msg in rx {
        let result = match msg {
            Rendered::Begin {
                meta,
                stamp,
                rgb,
                depth,
            } => {
                failed = false;
                rec.begin_episode(*meta, stamp, &rgb, depth.as_ref())
                    .map(|_| None)
            }
            Rendered::Joint(sample) if !failed => rec.push_joint_state(&sample).map(|_| None),
            Rendered::Joint(_) => Ok(None),
            Rendered::Frame { stamp, rgb } => {
                backlog.fetch_sub(1, Ordering::SeqCst);
                if failed {
                    Ok(None)
                } else {
                    rec.push_frame(stamp, &rgb).map(|_| None)
                }
            }
            Rendered::Skipped => {
                backlog.fetch_sub(1, Ordering::SeqCst);
                Ok(None)
            }
            Rendered::End { label } if !failed => rec
                .end_episode(label)
                .map(|i| Some(RecordEvent::Saved { index: i })),
            Rendered::End { .. } => Ok(None),
            Rendered::Discard => {
                rec.discard_episode();
                Ok(Some(RecordEvent::Discarded))
            }
        };
        match result {
            Ok(Some(e)) => send(e),
            Ok(None) => {}
            Err(e) => {
                failed = true;
                rec.discard_episode();
                send(RecordEvent::Error(format!(
                    "{}: {e} (the episode in progress was dropped; saved ones are intact)",
                    path.display()
                )));
            }
        }
    }
    let path = rec.path().to_path_buf();
    match rec.finish() {
        Ok(n) => send(RecordEvent::Finished { path, episodes: n }),
        Err(e) => send(RecordEvent::Error(e.to_string())),
    }
}
