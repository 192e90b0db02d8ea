//! The background logger: a `rerun::RecordingStream` owned by a worker thread that runs
//! submitted logging jobs in order, so the loop being observed only pays for a channel send.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::Duration;

use rerun::sink::MemorySinkStorage;
use rerun::{RecordingStream, RecordingStreamBuilder};

use crate::RerunError;

/// The address a running viewer listens on by default (`rerun` with no arguments).
pub const DEFAULT_VIEWER_ADDR: &str = "rerun+http://127.0.0.1:9876/proxy";

/// How long [`Logger::finish`] waits for a viewer to take the last data before giving up.
const VIEWER_FLUSH_TIMEOUT: Duration = Duration::from_secs(30);

/// Where a recording goes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Sink {
    /// An `.rrd` file, created (or truncated) by [`Logger::new`].
    File(PathBuf),
    /// A running viewer over gRPC; `None` is [`DEFAULT_VIEWER_ADDR`].
    Connect(Option<String>),
    /// In memory; [`Logger::finish`] returns the encoded `.rrd` bytes (tests).
    Memory,
}

impl std::fmt::Display for Sink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Sink::File(path) => write!(f, "file {}", path.display()),
            Sink::Connect(addr) => {
                write!(
                    f,
                    "viewer at {}",
                    addr.as_deref().unwrap_or(DEFAULT_VIEWER_ADDR)
                )
            }
            Sink::Memory => f.write_str("memory"),
        }
    }
}

/// One unit of logging work, run on the worker thread with the logger's recording.
pub type Job = Box<dyn FnOnce(&RecordingStream) -> Result<(), RerunError> + Send + 'static>;

/// What the worker hands back when it ends.
struct WorkerReport {
    first_error: Option<RerunError>,
    memory: Option<Vec<u8>>,
}

/// A recording fed from any thread through a channel and logged by one background thread.
///
/// Jobs run in submission order on a single thread, so time set with
/// `rec.set_time_sequence(..)` in one job stays set for the following ones. A failing job does
/// not stop later jobs; [`Logger::finish`] reports the first failure. Dropping the logger
/// without `finish` still flushes and joins, but discards errors.
///
/// ```
/// use rgmp_rerun::{log_scalar, Logger, Sink};
/// let logger = Logger::new("rgmp_doc", Sink::Memory).unwrap();
/// for trial in 0..3_i64 {
///     logger.submit(move |rec| {
///         rec.set_time_sequence("trial", trial);
///         log_scalar(rec, "scalars/trial", trial as f64)
///     });
/// }
/// let rrd = logger.finish().unwrap().expect("memory sinks return their bytes");
/// assert!(!rrd.is_empty());
/// ```
pub struct Logger {
    tx: Option<mpsc::Sender<Job>>,
    worker: Option<JoinHandle<WorkerReport>>,
    sink: Sink,
}

impl Logger {
    /// Opens `sink` for application `app_id`, sends [`crate::default_blueprint`] and starts the
    /// worker thread.
    pub fn new(app_id: &str, sink: Sink) -> Result<Logger, RerunError> {
        Self::with_blueprint(app_id, sink, Some(crate::default_blueprint()))
    }

    /// Like [`Logger::new`] with a chosen blueprint (`None`: let the viewer lay out itself).
    pub fn with_blueprint(
        app_id: &str,
        sink: Sink,
        blueprint: Option<rerun::blueprint::Blueprint>,
    ) -> Result<Logger, RerunError> {
        let app = rerun::ApplicationId::try_new(app_id).map_err(|e| RerunError::Data {
            entity: format!("application id {app_id:?}"),
            reason: e.to_string(),
        })?;
        let mut builder = RecordingStreamBuilder::new(app);
        if let Some(blueprint) = blueprint {
            builder = builder.with_blueprint(blueprint);
        }
        let opened = match &sink {
            Sink::File(path) => builder.save(path).map(|rec| (rec, None)),
            Sink::Connect(addr) => builder
                .connect_grpc_opts(addr.as_deref().unwrap_or(DEFAULT_VIEWER_ADDR))
                .map(|rec| (rec, None)),
            Sink::Memory => builder.memory().map(|(rec, storage)| (rec, Some(storage))),
        };
        let (rec, storage) = opened.map_err(|source| RerunError::Sink {
            sink: sink.to_string(),
            source,
        })?;
        let (tx, rx) = mpsc::channel::<Job>();
        let flush_timeout = match sink {
            Sink::Connect(_) => VIEWER_FLUSH_TIMEOUT,
            Sink::File(_) | Sink::Memory => Duration::MAX,
        };
        let sink_name = sink.to_string();
        let worker = std::thread::Builder::new()
            .name("rgmp-rerun".into())
            .spawn(move || run_worker(rec, storage, rx, flush_timeout, sink_name))
            .map_err(|e| RerunError::Worker {
                reason: format!("cannot spawn: {e}"),
            })?;
        Ok(Logger {
            tx: Some(tx),
            worker: Some(worker),
            sink,
        })
    }

    /// Where this logger records to.
    pub fn sink(&self) -> &Sink {
        &self.sink
    }

    /// Queues `job` for the worker and returns at once (an unbounded channel send: the caller
    /// never waits for logging; memory grows if it logs faster than the worker drains).
    pub fn submit<F>(&self, job: F)
    where
        F: FnOnce(&RecordingStream) -> Result<(), RerunError> + Send + 'static,
    {
        self.submit_boxed(Box::new(job));
    }

    /// [`Logger::submit`] for an already boxed [`Job`].
    pub fn submit_boxed(&self, job: Job) {
        if let Some(tx) = &self.tx {
            // The worker only stops when `tx` is dropped and never panics (jobs run under
            // catch_unwind), so a failed send cannot happen while `self` is alive.
            let _ = tx.send(job);
        }
    }

    /// Runs every queued job, flushes the sink and joins the worker. Returns the encoded
    /// `.rrd` bytes for [`Sink::Memory`] (`None` otherwise), or the first error (of a job, or
    /// of the final flush).
    pub fn finish(mut self) -> Result<Option<Vec<u8>>, RerunError> {
        let report = self.shut_down()?;
        match report.first_error {
            Some(err) => Err(err),
            None => Ok(report.memory),
        }
    }

    fn shut_down(&mut self) -> Result<WorkerReport, RerunError> {
        drop(self.tx.take());
        match self.worker.take() {
            Some(handle) => handle.join().map_err(|_| RerunError::Worker {
                reason: "the worker thread panicked".into(),
            }),
            None => Err(RerunError::Worker {
                reason: "already shut down".into(),
            }),
        }
    }
}

impl Drop for Logger {
    fn drop(&mut self) {
        if self.worker.is_some() {
            let _ = self.shut_down();
        }
    }
}

impl std::fmt::Debug for Logger {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Logger").field("sink", &self.sink).finish()
    }
}

impl WorkerReport {
    fn record(&mut self, err: RerunError) {
        self.first_error.get_or_insert(err);
    }
}

fn run_worker(
    rec: RecordingStream,
    storage: Option<MemorySinkStorage>,
    rx: mpsc::Receiver<Job>,
    flush_timeout: Duration,
    sink_name: String,
) -> WorkerReport {
    let mut report = WorkerReport {
        first_error: None,
        memory: None,
    };
    for job in rx {
        match catch_unwind(AssertUnwindSafe(|| job(&rec))) {
            Ok(Ok(())) => {}
            Ok(Err(err)) => report.record(err),
            Err(panic) => report.record(RerunError::JobPanicked {
                message: panic_message(panic.as_ref()),
            }),
        }
    }
    if let Err(err) = rec.flush_with_timeout(flush_timeout) {
        report.record(RerunError::Flush {
            sink: sink_name.clone(),
            reason: err.to_string(),
        });
    }
    if let Some(storage) = storage {
        match storage.drain_as_bytes() {
            Ok(bytes) => report.memory = Some(bytes),
            Err(err) => report.record(RerunError::Flush {
                sink: sink_name,
                reason: format!("encoding the memory recording: {err}"),
            }),
        }
    }
    // Dropping the last handle closes the sink (the file sink's writer thread is joined).
    drop(rec);
    report
}

fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = panic.downcast_ref::<&str>() {
        (*s).to_owned()
    } else if let Some(s) = panic.downcast_ref::<String>() {
        s.clone()
    } else {
        "(non-string panic payload)".to_owned()
    }
}
