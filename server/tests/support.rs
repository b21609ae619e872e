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

/// A running server process (killed when dropped) and its address.
pub struct Server(pub Child, pub String);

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
    std::thread::spawn(move || {
        let mut early = Vec::new();
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(addr) = line.split("listening on ").nth(1) {
                let _ = tx.send(Ok(addr.trim().to_string()));
            } else if early.len() < 40 {
                early.push(line);
            }
        }
        let _ = tx.send(Err(early.join("\n")));
    });
    match rx.recv_timeout(Duration::from_secs(20)) {
        Ok(Ok(addr)) => Server(child, addr),
        Ok(Err(log)) => panic!("the server ended before it listened:\n{log}"),
        Err(_) => panic!("the server did not log its address within 20 s"),
    }
}
