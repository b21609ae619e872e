//! What several test files need: the `omicam` binary as a real process.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// The `omicam` binary cargo built for these tests.
pub const BIN: &str = env!("CARGO_BIN_EXE_omicam");

/// An empty directory of this test process's own under the system's temp dir.
pub fn temp_dir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("omicam-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// A running server process (killed when dropped), its address, and its log so far.
pub struct Server(pub Child, pub String, Log);

/// The lines a server wrote to stderr, shared with the thread that reads them.
type Log = std::sync::Arc<std::sync::Mutex<Vec<String>>>;

impl Server {
    /// Waits up to `bound` for a log line containing `text`; the log so far if none came.
    pub fn wait_for_log(&self, text: &str, bound: Duration) -> Result<String, String> {
        let deadline = std::time::Instant::now() + bound;
        loop {
            let lines = self.2.lock().map(|l| l.clone()).unwrap_or_default();
            if let Some(line) = lines.iter().find(|l| l.contains(text)) {
                return Ok(line.clone());
            }
            if std::time::Instant::now() > deadline {
                return Err(lines.join("\n"));
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `omicam serve` on 127.0.0.1:0 and reads the bound address from its log.
pub fn serve(extra: &[&str]) -> Server {
    let mut cmd = Command::new(BIN);
    cmd.args(["serve", "--listen", "127.0.0.1:0"]).args(extra);
    spawn(cmd)
}

/// Starts `cmd`, a command that runs `omicam serve`, and reads the bound address from its log.
pub fn spawn(mut cmd: Command) -> Server {
    let mut child = cmd.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().expect("omicam starts");
    let stderr = child.stderr.take().expect("stderr is piped");
    let (tx, rx) = std::sync::mpsc::channel();
    let log = Log::default();
    let lines = log.clone();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(addr) = line.split("listening on ").nth(1) {
                let _ = tx.send(Ok(addr.trim().to_string()));
            }
            // Bounded: a test's server lives seconds, but a chatty one must not grow without end.
            if let Ok(mut l) = lines.lock()
                && l.len() < 10_000
            {
                l.push(line);
            }
        }
        let early = lines.lock().map(|l| l.iter().take(40).cloned().collect::<Vec<_>>().join("\n"));
        let _ = tx.send(Err(early.unwrap_or_default()));
    });
    match rx.recv_timeout(Duration::from_secs(20)) {
        Ok(Ok(addr)) => Server(child, addr, log),
        Ok(Err(log)) => panic!("the server ended before it listened:\n{log}"),
        Err(_) => panic!("the server did not log its address within 20 s"),
    }
}

/// Runs `cmd` to its end, or kills it after `bound` and returns `None`: for a command that must
/// give up by itself rather than hang.
pub fn output_within(cmd: &mut Command, bound: Duration) -> Option<std::process::Output> {
    let mut child = cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("the command starts");
    let deadline = std::time::Instant::now() + bound;
    while child.try_wait().expect("the command can be waited for").is_none() {
        if std::time::Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    Some(child.wait_with_output().expect("its output"))
}

/// A test that cannot run here (data, a tool or a kernel feature missing): says so on stderr,
/// and under CI, which must run every test, fails with `why`.
pub fn not_run(why: &str) {
    assert!(std::env::var_os("CI").is_none(), "{why} (CI must run this test)");
    eprintln!("SKIPPED: {why}");
}
