//! Node logging: ROS's console format on stderr, and `/rosout` when on DDS.
//!
//! A line looks like rcutils' default: `[INFO] [1765432100.123456789] [barn.filter]: text`.

use super::args::LogLevel;
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{SystemTime, UNIX_EPOCH};

/// Where a log line goes besides stderr (the DDS `/rosout` publisher).
pub trait LogSink: Send + Sync {
    fn log(&self, level: LogLevel, logger: &str, text: &str);
}

/// A node's logger: cheap to clone, safe to share between threads.
#[derive(Clone)]
pub struct Logger {
    name: String,
    level: LogLevel,
    stdout: bool,
    sink: Arc<Mutex<Option<Arc<dyn LogSink>>>>,
}

impl std::fmt::Debug for Logger {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Logger")
            .field("name", &self.name)
            .field("level", &self.level)
            .finish()
    }
}

impl Logger {
    /// A logger named after the node (`/barn/filter` logs as `barn.filter`).
    pub fn new(node_fqn: &str, level: LogLevel, stdout: bool) -> Logger {
        Logger {
            name: node_fqn.trim_start_matches('/').replace('/', "."),
            level,
            stdout,
            sink: Arc::new(Mutex::new(None)),
        }
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Also send every line (at or above the level) to `sink`.
    pub fn set_sink(&self, sink: Arc<dyn LogSink>) {
        if let Ok(mut s) = self.sink.lock() {
            *s = Some(sink);
        }
    }

    pub fn enabled(&self, level: LogLevel) -> bool {
        level >= self.level
    }

    pub fn log(&self, level: LogLevel, text: &str) {
        if !self.enabled(level) {
            return;
        }
        if self.stdout {
            let now = SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .unwrap_or_default();
            eprintln!(
                "[{}] [{}.{:09}] [{}]: {}",
                level.as_str(),
                now.as_secs(),
                now.subsec_nanos(),
                self.name,
                text
            );
        }
        let sink = self.sink.lock().ok().and_then(|s| s.clone());
        if let Some(sink) = sink {
            sink.log(level, &self.name, text);
        }
    }

    pub fn debug(&self, text: impl AsRef<str>) {
        self.log(LogLevel::Debug, text.as_ref());
    }

    pub fn info(&self, text: impl AsRef<str>) {
        self.log(LogLevel::Info, text.as_ref());
    }

    pub fn warn(&self, text: impl AsRef<str>) {
        self.log(LogLevel::Warn, text.as_ref());
    }

    pub fn error(&self, text: impl AsRef<str>) {
        self.log(LogLevel::Error, text.as_ref());
    }
}

static PROCESS_LOGGER: OnceLock<Logger> = OnceLock::new();

/// Makes `log` the logger of the node this process runs (the runtime does this at
/// start-up, before the node's worker is built); later calls change nothing.
pub fn set_process_logger(log: Logger) {
    let _ = PROCESS_LOGGER.set(log);
}

/// The logger of the node this process runs, for a worker that logs by itself (a rate
/// limited summary, say); before start-up, an INFO logger to stderr named after the
/// program.
pub fn process_logger() -> Logger {
    PROCESS_LOGGER
        .get_or_init(|| Logger::new("/livestock_perception", LogLevel::Info, true))
        .clone()
}
