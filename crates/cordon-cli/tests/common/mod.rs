//! What the process tests share: children killed when dropped, scratch
//! directories, free loopback ports, and a child's standard error read
//! line by line.
#![allow(dead_code)]

mod scratch;
pub use scratch::Scratch;

use std::io::{BufRead, BufReader};
use std::net::UdpSocket;
use std::process::{Child, Command};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// A child process killed when dropped.
pub struct Proc(pub Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Proc {
    /// Waits up to `limit` for the process to end by itself.
    pub fn wait_for(&mut self, limit: Duration) -> std::process::ExitStatus {
        let start = Instant::now();
        loop {
            if let Some(s) = self.0.try_wait().unwrap() {
                return s;
            }
            assert!(start.elapsed() < limit, "still running after {limit:?}");
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

pub fn cordon() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cordon"))
}

pub fn scratch(name: &str) -> Scratch {
    Scratch::new("proc", name, true)
}

/// A UDP port free on loopback now.
pub fn free_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The agent's standard error, line by line, on a channel.
pub fn lines(p: &mut Proc) -> mpsc::Receiver<String> {
    let err = p.0.stderr.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(err).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                return;
            }
        }
    });
    rx
}

pub fn wait_line(rx: &mpsc::Receiver<String>, needle: &str, limit: Duration) -> Vec<String> {
    let start = Instant::now();
    let mut seen = Vec::new();
    while start.elapsed() < limit {
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(l) => {
                let hit = l.contains(needle);
                seen.push(l);
                if hit {
                    return seen;
                }
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
    }
    panic!("no line with {needle:?} within {limit:?}; saw {seen:#?}");
}

/// The rest of a process's lines, up to its end of output (or 10 s).
pub fn drain(rx: &mpsc::Receiver<String>) -> String {
    let start = Instant::now();
    let mut rest = Vec::new();
    while start.elapsed() < Duration::from_secs(10) {
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(l) => rest.push(l),
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
    }
    rest.join("\n")
}

/// The Table 1 case 4 preset with `duration` s of law instead of 200 s.
pub fn table1_case4(duration: f64) -> String {
    std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/table1-case4.toml"
    ))
    .unwrap()
    .replace("duration = 200.0", &format!("duration = {duration}"))
}
