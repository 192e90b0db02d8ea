//! Background work: every slow thing (a pipeline step, loading or building a skill library,
//! reading a recording, sending to Rerun) runs on its own thread and comes back to the UI as an
//! [`Action`] on one channel. The UI thread never waits: it drains the channel once a frame.

use crate::state::Action;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::Arc;

/// The channel workers answer on, and a way to wake the UI when they do.
pub struct Workers {
    tx: Sender<Action>,
    rx: Receiver<Action>,
    waker: Option<egui::Context>,
    running: Arc<AtomicUsize>,
}

impl Default for Workers {
    fn default() -> Self {
        let (tx, rx) = channel();
        Workers {
            tx,
            rx,
            waker: None,
            running: Arc::new(AtomicUsize::new(0)),
        }
    }
}

impl Workers {
    /// Wake this context (request a repaint) whenever a worker answers.
    pub fn set_waker(&mut self, ctx: egui::Context) {
        self.waker = Some(ctx);
    }

    /// Runs `job` on a new named thread; its result is applied on the UI thread later.
    pub fn spawn(&self, name: &str, job: impl FnOnce() -> Action + Send + 'static) {
        let tx = self.tx.clone();
        let waker = self.waker.clone();
        let running = Arc::clone(&self.running);
        running.fetch_add(1, Ordering::SeqCst);
        let spawned = std::thread::Builder::new()
            .name(format!("rgmp-{name}"))
            .spawn(move || {
                let action = job();
                let _ = tx.send(action);
                running.fetch_sub(1, Ordering::SeqCst);
                if let Some(w) = waker {
                    w.request_repaint();
                }
            });
        if let Err(e) = spawned {
            self.running.fetch_sub(1, Ordering::SeqCst);
            let _ = self
                .tx
                .send(Action::Notice(format!("could not start a thread: {e}")));
        }
    }

    /// A sender for long-lived workers (the recorder) that report more than once.
    pub fn sender(&self) -> Sender<Action> {
        self.tx.clone()
    }

    /// The waker, for long-lived workers.
    pub fn waker(&self) -> Option<egui::Context> {
        self.waker.clone()
    }

    /// Everything the workers have answered so far.
    pub fn drain(&self) -> Vec<Action> {
        self.rx.try_iter().collect()
    }

    /// Threads started by [`spawn`](Self::spawn) that have not answered yet.
    pub fn running(&self) -> usize {
        self.running.load(Ordering::SeqCst)
    }
}
