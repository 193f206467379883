//! Bounded waits on the node processes a test starts.
// Each test crate that includes the support module uses only some of these.
#![allow(dead_code)]

use std::io::Read;
use std::process::{Child, ExitStatus};
use std::time::{Duration, Instant};

/// What the child wrote to its piped stderr (empty when it was not piped or was taken).
pub fn stderr_text(child: &mut Child) -> String {
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut err);
    }
    err
}

/// Waits for a child to exit, up to `limit`; kills it and fails the test past that.
pub fn wait_exit(child: &mut Child, limit: Duration, what: &str) -> ExitStatus {
    let deadline = Instant::now() + limit;
    loop {
        if let Some(status) = child.try_wait().expect("wait works") {
            return status;
        }
        if Instant::now() >= deadline {
            let _ = child.kill();
            let _ = child.wait();
            let err = stderr_text(child);
            panic!("{what} did not finish within {limit:?}:\n{err}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}
