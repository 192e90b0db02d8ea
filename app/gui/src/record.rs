//! The recorder worker: owns a `core::record::Recorder` on its own thread, so PNG encoding,
//! frame rendering and the per-episode flush never run on the UI thread. The UI sends joint
//! samples (100 Hz) and frame requests (30 Hz) on the simulated clock; the worker renders each
//! requested frame from the head camera with the arm at that instant, and writes the episode
//! durably when it ends (the same crash-safe path as `rgmp collect`).

use crate::state::{Action, RecordEvent};
use rgmp::record::{DepthImage, EpisodeMeta, JointSample, Recorder, Timestamp};
use rgmp::robot::Robot;
use rgmp::scene::{RenderOptions, Scene};
use rgmp::JointTarget;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{channel, Sender};
use std::sync::Arc;

/// Image frames per second recorded during an episode.
pub const FRAME_HZ: f64 = 30.0;
/// Size of the frames recorded during the motion (the observation that training reads is
/// recorded at the scene's full size). Half of 640×480 keeps the CPU renderer at 30 Hz.
pub const FRAME_SIZE: [u32; 2] = [320, 240];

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

/// The UI's handle on a recorder thread.
pub struct RecorderHandle {
    tx: Sender<RecMsg>,
    /// Frame requests not rendered yet.
    pub backlog: Arc<AtomicUsize>,
    /// Largest backlog seen.
    pub max_backlog: Arc<AtomicUsize>,
    pub path: PathBuf,
}

impl RecorderHandle {
    /// Creates the file (never overwriting one) and starts the thread.
    pub fn start(
        path: &Path,
        robot: Arc<Robot>,
        reply: Sender<Action>,
        waker: Option<egui::Context>,
    ) -> Result<RecorderHandle, String> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        }
        let mut rec = Recorder::create(path).map_err(|e| e.to_string())?;
        let (tx, rx) = channel::<RecMsg>();
        let backlog = Arc::new(AtomicUsize::new(0));
        let max_backlog = Arc::new(AtomicUsize::new(0));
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
                let mut scene: Option<Arc<Scene>> = None;
                let mut failed = false;
                for msg in rx {
                    let result = match msg {
                        RecMsg::Begin {
                            meta,
                            stamp,
                            scene: s,
                            joints,
                            opening,
                        } => {
                            failed = false;
                            let frame = s.render(
                                &robot,
                                &RenderOptions {
                                    joints: Some(joints),
                                    gripper_opening: opening,
                                    ..RenderOptions::default()
                                },
                            );
                            let depth =
                                DepthImage::from_raw(frame.width(), frame.height(), frame.depth);
                            // The motion frames are rendered smaller (see FRAME_SIZE).
                            let mut small = (*s).clone();
                            small.camera.intrinsics = small
                                .camera
                                .intrinsics
                                .resized(FRAME_SIZE[0], FRAME_SIZE[1]);
                            scene = Some(Arc::new(small));
                            rec.begin_episode(*meta, stamp, &frame.rgb, depth.as_ref())
                                .map(|_| None)
                        }
                        RecMsg::Joint(sample) if !failed => {
                            rec.push_joint_state(&sample).map(|_| None)
                        }
                        RecMsg::Frame {
                            stamp,
                            joints,
                            opening,
                        } => {
                            bl.fetch_sub(1, Ordering::SeqCst);
                            match (&scene, failed) {
                                (Some(s), false) => {
                                    let frame = s.render(
                                        &robot,
                                        &RenderOptions {
                                            joints: Some(joints),
                                            gripper_opening: opening,
                                            ..RenderOptions::default()
                                        },
                                    );
                                    rec.push_frame(stamp, &frame.rgb).map(|_| None)
                                }
                                _ => Ok(None),
                            }
                        }
                        RecMsg::End { label } => rec
                            .end_episode(label)
                            .map(|i| Some(RecordEvent::Saved { index: i })),
                        RecMsg::Discard => {
                            rec.discard_episode();
                            Ok(Some(RecordEvent::Discarded))
                        }
                        RecMsg::Finish => break,
                        RecMsg::Joint(_) => Ok(None),
                    };
                    match result {
                        Ok(Some(e)) => send(e),
                        Ok(None) => {}
                        Err(e) => {
                            failed = true;
                            rec.discard_episode();
                            send(RecordEvent::Error(format!(
                                "{}: {e} (the episode in progress was dropped; saved ones are \
                                 intact)",
                                path_buf.display()
                            )));
                        }
                    }
                }
                let path = rec.path().to_path_buf();
                match rec.finish() {
                    Ok(n) => send(RecordEvent::Finished { path, episodes: n }),
                    Err(e) => send(RecordEvent::Error(e.to_string())),
                }
            })
            .map_err(|e| format!("could not start the recorder thread: {e}"))?;
        Ok(RecorderHandle {
            tx,
            backlog,
            max_backlog,
            path: path.to_path_buf(),
        })
    }

    /// Sends a message; a frame request counts into the backlog.
    pub fn send(&self, msg: RecMsg) {
        if matches!(msg, RecMsg::Frame { .. }) {
            let n = self.backlog.fetch_add(1, Ordering::SeqCst) + 1;
            self.max_backlog.fetch_max(n, Ordering::SeqCst);
        }
        let _ = self.tx.send(msg);
    }

    pub fn backlog(&self) -> usize {
        self.backlog.load(Ordering::SeqCst)
    }
}
