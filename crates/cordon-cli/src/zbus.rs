//! The data bus over Zenoh (the `zenoh` feature): `cordon world` is a
//! Zenoh router listening on one endpoint; agents, `cordon fleet`'s
//! recorder and any other reader (a Python `eclipse-zenoh` session) are
//! clients connecting to it. Multicast scouting is off, so nothing is
//! found or sent beyond the endpoints named. Keys and layouts: [`crate::bus`]
//! and docs/bus.md.

use std::sync::mpsc::Sender;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use zenoh::Wait as _;

use crate::app::AppError;
use crate::faults::{DelayLine, Faults};

/// How long a client waits for its router to appear.
pub const CONNECT_WAIT: Duration = Duration::from_secs(30);

/// The default endpoint: where `cordon world` listens and agents connect.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// One side of the bus.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Role {
    /// A router listening on an endpoint (`cordon world`).
    Listen(String),
    /// A client of the router at an endpoint (an agent, a recorder). It
    /// keeps trying to reach the router for [`CONNECT_WAIT`] if it is not
    /// up yet.
    Connect(String),
}

/// A message as received.
#[derive(Clone, Debug)]
pub struct Incoming {
    /// Its key.
    pub key: String,
    /// Its payload (a JSON object).
    pub payload: Vec<u8>,
    /// When it was received (after any fault delay: when it was released).
    pub at: Instant,
}

/// An open Zenoh session.
pub struct Bus {
    session: zenoh::Session,
    subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
}

fn failed(what: String) -> impl FnOnce(zenoh::Error) -> AppError {
    move |e| AppError::Failed(anyhow::anyhow!("{what}: {e}"))
}

/// Checks an endpoint's form (`PROTOCOL/ADDRESS`, e.g. `tcp/127.0.0.1:7447`).
pub fn check_endpoint(flag: &str, endpoint: &str) -> Result<(), AppError> {
    match endpoint.split_once('/') {
        Some((proto, addr)) if !addr.is_empty() && proto == "tcp" => Ok(()),
        _ => Err(AppError::Input(format!(
            "{flag} {endpoint}: a Zenoh endpoint is tcp/HOST:PORT (e.g. {DEFAULT_ENDPOINT}); this build has the TCP transport only"
        ))),
    }
}

impl Bus {
    /// Opens a session as `role`.
    pub fn open(role: &Role) -> Result<Bus, AppError> {
        let mut config = zenoh::Config::default();
        let (mode, key, endpoint) = match role {
            Role::Listen(e) => ("router", "listen/endpoints", e),
            Role::Connect(e) => ("client", "connect/endpoints", e),
        };
        check_endpoint("--zenoh", endpoint)?;
        let set = |c: &mut zenoh::Config, k: &str, v: String| {
            c.insert_json5(k, &v)
                .map_err(failed(format!("Zenoh configuration {k} = {v}")))
        };
        set(&mut config, "mode", format!("{mode:?}"))?;
        set(&mut config, key, serde_json::json!([endpoint]).to_string())?;
        set(&mut config, "scouting/multicast/enabled", "false".into())?;
        if mode == "router" {
            set(&mut config, "listen/exit_on_failure", "true".into())?;
        }
        // A client keeps trying for CONNECT_WAIT: its router may start after it.
        let started = Instant::now();
        let session = loop {
            match zenoh::open(config.clone()).wait() {
                Ok(s) => break s,
                Err(e) => {
                    let retry = matches!(role, Role::Connect(_))
                        && started.elapsed() < CONNECT_WAIT
                        && !crate::interrupt::stopped();
                    if !retry {
                        return Err(failed(match role {
                            Role::Listen(e) => format!("cannot listen for Zenoh on {e}"),
                            Role::Connect(e) => {
                                format!("no Zenoh router on {e} within {} s", CONNECT_WAIT.as_secs())
                            }
                        })(e));
                    }
                    std::thread::sleep(Duration::from_millis(100));
                }
            }
        };
        Ok(Bus {
            session,
            subscribers: Vec::new(),
        })
    }

    /// A publisher on `key`.
    pub fn publisher(&self, key: String) -> Result<Publisher, AppError> {
        let p = self
            .session
            .declare_publisher(key.clone())
            .wait()
            .map_err(failed(format!("cannot publish on {key}")))?;
        Ok(Publisher { inner: p, key })
    }

    /// Puts one message on `key` without a declared publisher.
    pub fn put(&self, key: &str, payload: Vec<u8>) -> Result<(), AppError> {
        self.session
            .put(key, payload)
            .wait()
            .map_err(failed(format!("cannot publish on {key}")))
    }

    /// Every message on `key` (a key expression) goes to `tx`, at once.
    pub fn subscribe(&mut self, key: &str, tx: Sender<Incoming>) -> Result<(), AppError> {
        let tx = Mutex::new(tx);
        let s = self
            .session
            .declare_subscriber(key.to_string())
            .callback(move |sample| {
                let m = Incoming {
                    key: sample.key_expr().as_str().to_string(),
                    payload: sample.payload().to_bytes().into_owned(),
                    at: Instant::now(),
                };
                if let Ok(tx) = tx.lock() {
                    let _ = tx.send(m);
                }
            })
            .wait()
            .map_err(failed(format!("cannot subscribe to {key}")))?;
        self.subscribers.push(s);
        Ok(())
    }

    /// Every message on `key` goes into `line` (through its faults); the
    /// reader takes them out when they are released.
    pub fn subscribe_faulty(
        &mut self,
        key: &str,
        line: Arc<Mutex<DelayLine<Incoming>>>,
    ) -> Result<(), AppError> {
        let s = self
            .session
            .declare_subscriber(key.to_string())
            .callback(move |sample| {
                let now = Instant::now();
                let m = Incoming {
                    key: sample.key_expr().as_str().to_string(),
                    payload: sample.payload().to_bytes().into_owned(),
                    at: now,
                };
                if let Ok(mut l) = line.lock() {
                    l.push(now, m);
                }
            })
            .wait()
            .map_err(failed(format!("cannot subscribe to {key}")))?;
        self.subscribers.push(s);
        Ok(())
    }

    /// Closes the session.
    pub fn close(self) {
        for s in self.subscribers {
            let _ = s.undeclare().wait();
        }
        let _ = self.session.close().wait();
    }
}

/// A declared publisher.
pub struct Publisher {
    inner: zenoh::pubsub::Publisher<'static>,
    key: String,
}

impl Publisher {
    /// Puts one message. A failure is reported, not fatal: the bus is
    /// best effort, as a radio link is.
    pub fn put(&self, payload: Vec<u8>) {
        if let Err(e) = self.inner.put(payload).wait() {
            eprintln!("cannot publish on {}: {e}", self.key);
        }
    }

    /// Its key.
    pub fn key(&self) -> &str {
        &self.key
    }
}

/// The inbox of a reader whose link may be faulty: messages arrive through
/// a [`DelayLine`] and are taken when released.
#[derive(Clone)]
pub struct Inbox {
    line: Arc<Mutex<DelayLine<Incoming>>>,
}

impl Inbox {
    /// An inbox with `faults`, seeded by `seed`.
    pub fn new(faults: Faults, seed: u64) -> Self {
        Inbox {
            line: Arc::new(Mutex::new(DelayLine::new(faults, seed))),
        }
    }

    /// Subscribes `bus` to `key` into this inbox.
    pub fn subscribe(&self, bus: &mut Bus, key: &str) -> Result<(), AppError> {
        bus.subscribe_faulty(key, Arc::clone(&self.line))
    }

    /// The messages released by now, in release order.
    pub fn drain(&self, mut each: impl FnMut(Incoming)) {
        let now = Instant::now();
        loop {
            let m = match self.line.lock() {
                Ok(mut l) => l.pop(now),
                Err(_) => None,
            };
            match m {
                Some(mut m) => {
                    m.at = now;
                    each(m)
                }
                None => break,
            }
        }
    }

    /// Messages lost and passed so far.
    pub fn counts(&self) -> (u64, u64) {
        self.line.lock().map_or((0, 0), |l| (l.lost(), l.passed()))
    }
}
