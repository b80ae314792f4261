//! `cordon fleet`: the paper's system as separate processes on one machine
//! (docs/fleet.md). It starts `cordon world` (the vehicles, their PX4-like
//! MAVLink faces, the sensors and the Zenoh router) and one `cordon agent`
//! per vehicle, records every bus message into `log.mcap`, applies the
//! faults asked for, waits for the agents to finish, stops the world, and
//! writes the same `summary.json` as `cordon run`, computed from the
//! world's ground truth by `cordon replay`.
//!
//! **Faults.** `--loss P` and `--delay MS` are applied where each process
//! receives: the world's MAVLink faces (the setpoints and commands) and
//! each agent's MAVLink link and bus inbox, so every link loses a fraction
//! P of its messages in both directions and delays each by MS to 1.5 MS,
//! which reorders those closer together than MS / 2. The delay is in the
//! world's time: at `--speed X` it is MS / X of wall time. `--kill ID@T`
//! kills agent ID (SIGKILL) when the world's clock reaches T s, and
//! `--restart ID@T` starts it again at T s, for the rest of its law's
//! duration. The recorder's own subscription is not faulty: the log is the
//! ground truth and what was sent.

use std::fs::File;
use std::net::{TcpListener, TcpStream, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{channel, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use serde_json::json;

use crate::app::{self, AppError};
use crate::bus::{self, AgentMsg, Keys, Topic, Truth};
use crate::faults::Faults;
use crate::interrupt;
use crate::mcap_log::{McapLog, Source};
use crate::scenario::Overrides;
use crate::staging::{check_out_dir, Staging};
use crate::zbus::{Bus, Role};

/// What `cordon fleet` writes (besides the plots `cordon replay` makes).
pub const FLEET_FILES: &[&str] = &["fleet.json", "world.json", "log.mcap"];

/// Simulated seconds allowed for take-off and the start of every agent.
pub const START_ALLOWANCE: f64 = 90.0;

/// `cordon fleet`'s arguments.
#[derive(Clone, Debug, clap::Args)]
pub struct FleetArgs {
    /// Scenario file or preset name (with a [vehicle] section).
    pub scenario: String,
    /// Output directory: summary.json, the plots, log.mcap, world.json,
    /// fleet.json and every process's log in logs/.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Simulated seconds per wall-clock second.
    #[arg(long, value_name = "X", default_value_t = 1.0, value_parser = crate::positive_number, allow_negative_numbers = true)]
    pub speed: f64,
    /// The probability that any message on any link is lost.
    #[arg(long, value_name = "P", default_value_t = 0.0)]
    pub loss: f64,
    /// Delay of every message on every link (ms of simulated time), plus
    /// up to half as much again at random, which reorders them.
    #[arg(long, value_name = "MS", default_value_t = 0.0)]
    pub delay: f64,
    /// Kill agent ID when the world's clock reaches T seconds (repeatable).
    #[arg(long, value_name = "ID@T")]
    pub kill: Vec<String>,
    /// Start agent ID again at T seconds (repeatable).
    #[arg(long, value_name = "ID@T")]
    pub restart: Vec<String>,
    /// Print nothing but errors.
    #[arg(long, short)]
    pub quiet: bool,
}

/// What the recorder has seen: the world's clock, and each agent's first law start.
struct Seen {
    sim_t: f64,
    truths: u64,
    law_start: Vec<Option<f64>>,
}

/// A kill or restart at a time of the world's clock.
#[derive(Clone, Debug, PartialEq)]
struct Event {
    agent: usize,
    t: f64,
    kill: bool,
    done: bool,
}

fn parse_event(flag: &str, text: &str, ids: &[String], kill: bool) -> Result<Event, AppError> {
    let bad = |why: &str| AppError::Input(format!("{flag} {text}: {why}"));
    let (id, t) = text
        .rsplit_once('@')
        .ok_or_else(|| bad("expected ID@SECONDS, e.g. A1@30"))?;
    let agent = ids.iter().position(|i| i == id).ok_or_else(|| {
        bad(&format!(
            "no agent {id:?} (the scenario's agents: {})",
            ids.join(", ")
        ))
    })?;
    let t: f64 = t
        .parse()
        .ok()
        .filter(|t: &f64| t.is_finite() && *t >= 0.0)
        .ok_or_else(|| bad("the time must be a number of seconds, at least 0"))?;
    Ok(Event {
        agent,
        t,
        kill,
        done: false,
    })
}

/// A child process, stopped when dropped.
struct Proc {
    child: Child,
    name: String,
}

impl Proc {
    fn interrupt(&self) {
        #[cfg(unix)]
        // SAFETY: kill(2) on our own child's pid has no memory effects.
        unsafe {
            libc::kill(self.child.id() as libc::pid_t, libc::SIGINT);
        }
        #[cfg(not(unix))]
        let _ = self.child.id();
    }

    /// Interrupts it, waits up to `grace`, then kills it.
    fn stop(&mut self, grace: Duration) -> Option<ExitStatus> {
        if let Ok(Some(s)) = self.child.try_wait() {
            return Some(s);
        }
        self.interrupt();
        let start = Instant::now();
        while start.elapsed() < grace {
            if let Ok(Some(s)) = self.child.try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.child.kill();
        self.child.wait().ok()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// A free TCP port on loopback now.
pub fn free_tcp_port() -> Result<u16, AppError> {
    let l = TcpListener::bind("127.0.0.1:0").context("cannot find a free TCP port on loopback")?;
    Ok(l.local_addr()
        .context("cannot find a free TCP port on loopback")?
        .port())
}

/// A base port `b` with `b .. b + count` free for UDP on loopback now.
pub fn free_udp_run(count: usize) -> Result<u16, AppError> {
    // Start from a port the system hands out, and step on from there.
    for attempt in 0..200u32 {
        let s = UdpSocket::bind("127.0.0.1:0").context("cannot bind UDP on loopback")?;
        let start = s.local_addr().context("cannot bind UDP on loopback")?.port() as usize;
        drop(s);
        let base = if start + count <= 65535 {
            start
        } else {
            1024 + (attempt as usize * 997) % 30000
        };
        let held: Vec<_> = (0..count)
            .map_while(|k| UdpSocket::bind(("127.0.0.1", (base + k) as u16)).ok())
            .collect();
        if held.len() == count {
            return Ok(base as u16);
        }
    }
    Err(AppError::Failed(anyhow::anyhow!(
        "cannot find {count} consecutive free UDP ports on loopback"
    )))
}

fn spawn(exe: &Path, args: &[String], log: &Path, name: &str) -> Result<Proc, AppError> {
    let out = File::create(log).with_context(|| format!("cannot write {}", log.display()))?;
    let err = out.try_clone().context("cannot share a log file")?;
    let child = Command::new(exe)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::from(out))
        .stderr(Stdio::from(err))
        .spawn()
        .with_context(|| format!("cannot start {name}"))?;
    Ok(Proc {
        child,
        name: name.to_string(),
    })
}

/// `cordon fleet`.
pub fn fleet(args: &FleetArgs) -> Result<(), AppError> {
    let sc = app::load(&args.scenario, &Overrides::default())?;
    let (scenario_text, _) = app::read_source(&args.scenario)?;
    let setup = sc.vehicle.as_ref().ok_or_else(|| {
        AppError::Input(format!(
            "{}: has no [vehicle] section; `cordon fleet` flies vehicles (docs/scenario-v2.md)",
            args.scenario
        ))
    })?;
    let n = sc.agent_ids.len();
    if n > 250 {
        return Err(AppError::Input(format!(
            "{}: {n} vehicles; a fleet has at most 250 (MAVLink system ids and one process each)",
            args.scenario
        )));
    }
    Faults::new(args.loss, args.delay).map_err(AppError::Input)?;
    let mut events = Vec::new();
    for k in &args.kill {
        events.push(parse_event("--kill", k, &sc.agent_ids, true)?);
    }
    for r in &args.restart {
        events.push(parse_event("--restart", r, &sc.agent_ids, false)?);
    }
    events.sort_by(|a, b| a.t.total_cmp(&b.t));
    let mut owned: Vec<String> = FLEET_FILES.iter().map(|s| s.to_string()).collect();
    owned.extend(
        crate::staging::RUN_FILES
            .iter()
            .filter(|f| !FLEET_FILES.contains(f))
            .map(|s| s.to_string()),
    );
    owned.push("logs/world.log".into());
    for id in &sc.agent_ids {
        owned.push(format!("logs/agent-{id}.log"));
        owned.push(format!("logs/agent-{id}.restart.log"));
    }
    check_out_dir(&args.out, &owned).map_err(AppError::Input)?;
    let exe = std::env::current_exe().context("cannot find the cordon executable")?;
    let mut stage = Staging::new(&args.out, &owned)?;
    let scratch = std::env::temp_dir().join(format!("cordon-fleet-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    std::fs::create_dir_all(&scratch).with_context(|| format!("cannot create {}", scratch.display()))?;
    let result = fly_fleet(
        args,
        &sc,
        setup,
        &scenario_text,
        &events,
        &exe,
        &mut stage,
        &scratch,
    );
    let _ = std::fs::remove_dir_all(&scratch);
    match result? {
        Ok(report) => {
            stage.commit()?;
            if !args.quiet {
                crate::outln!("{report}")?;
            }
            Ok(())
        }
        Err(failure) => {
            // The processes' logs and fleet.json say what happened.
            stage.commit()?;
            Err(AppError::Failed(anyhow::anyhow!(
                "{failure}; see {} and {}",
                args.out.join("fleet.json").display(),
                args.out.join("logs").display()
            )))
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn fly_fleet(
    args: &FleetArgs,
    sc: &crate::scenario::Scenario,
    _setup: &crate::vehicle::VehicleSetup,
    scenario_text: &str,
    events: &[Event],
    exe: &Path,
    stage: &mut Staging,
    scratch: &Path,
) -> Result<Result<String, String>, AppError> {
    let n = sc.agent_ids.len();
    let keys = Keys::new(bus::DEFAULT_PREFIX).map_err(AppError::Input)?;
    let zport = free_tcp_port()?;
    let endpoint = format!("tcp/127.0.0.1:{zport}");
    let base = free_udp_run(2 * n)?;
    let (client_base, vehicle_base) = (base, base + n as u16);
    // The delay is simulated time; each process takes wall milliseconds.
    let wall_delay = args.delay / args.speed;
    let num = |x: f64| format!("{x}");
    let world_out = scratch.join("world");
    let mut world_args: Vec<String> = vec![
        "world".into(),
        args.scenario.clone(),
        "--speed".into(),
        num(args.speed),
        "--zenoh".into(),
        endpoint.clone(),
        "--client-port-base".into(),
        client_base.to_string(),
        "--vehicle-port-base".into(),
        vehicle_base.to_string(),
        "--out".into(),
        world_out.display().to_string(),
    ];
    if args.loss > 0.0 || wall_delay > 0.0 {
        world_args.extend(["--loss".into(), num(args.loss), "--delay".into(), num(wall_delay)]);
    }
    interrupt::cooperative(true);
    let mut world = spawn(exe, &world_args, &stage.path("logs/world.log"), "the world")?;
    // Wait for the router.
    let started = Instant::now();
    while TcpStream::connect(("127.0.0.1", zport)).is_err() {
        if let Ok(Some(s)) = world.child.try_wait() {
            return Err(AppError::Failed(anyhow::anyhow!(
                "the world exited at start ({s}); see {}",
                args.out.join("logs/world.log").display()
            )));
        }
        if started.elapsed() > Duration::from_secs(20) || interrupt::stopped() {
            world.stop(Duration::from_secs(2));
            return Err(AppError::Failed(anyhow::anyhow!(
                "the world's bus did not open on {endpoint} within 20 s"
            )));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut recorder = Bus::open(&Role::Connect(endpoint.clone()))?;
    let (tx, rx) = channel::<crate::zbus::Incoming>();
    recorder.subscribe(&keys.all(), tx)?;
    let log_path = stage.path("log.mcap");
    let mut log = McapLog::create(&log_path, &Source::new(scenario_text), keys.clone())?;
    // The recorder has a thread of its own, so a slow disk (or a slow
    // build) never holds up the fleet's clock.
    let seen = Arc::new(Mutex::new(Seen {
        sim_t: 0.0,
        truths: 0,
        law_start: vec![None; n],
    }));
    let stop_recording = Arc::new(AtomicBool::new(false));
    let recording = {
        let (seen, stop, keys, ids) = (
            Arc::clone(&seen),
            Arc::clone(&stop_recording),
            keys.clone(),
            sc.agent_ids.clone(),
        );
        // Two threads: one follows the clock and the agents' law starts as
        // messages arrive, the other writes them, so a log that falls
        // behind never holds back the fleet's clock (and its events).
        let (to_log, for_log) = channel::<crate::zbus::Incoming>();
        let writer = std::thread::spawn(move || -> Result<McapLog, AppError> {
            while let Ok(m) = for_log.recv() {
                log.record(&m.key, &m.payload)?;
            }
            Ok(log)
        });
        std::thread::spawn(move || -> Result<McapLog, AppError> {
            loop {
                let m = match rx.recv_timeout(Duration::from_millis(50)) {
                    Ok(m) => m,
                    Err(RecvTimeoutError::Timeout) if stop.load(Ordering::Relaxed) => break,
                    Err(RecvTimeoutError::Timeout) => continue,
                    Err(RecvTimeoutError::Disconnected) => break,
                };
                match keys.parse(&m.key) {
                    Some((Topic::Truth, _)) => {
                        if let Ok(tr) = bus::decode::<Truth>(&m.payload) {
                            let mut s = seen.lock().unwrap_or_else(|e| e.into_inner());
                            s.sim_t = s.sim_t.max(tr.t);
                            s.truths += 1;
                        }
                    }
                    Some((Topic::Agent, id)) => {
                        if let (Some(i), Ok(a)) = (
                            ids.iter().position(|x| x == id),
                            bus::decode::<AgentMsg>(&m.payload),
                        ) {
                            let mut s = seen.lock().unwrap_or_else(|e| e.into_inner());
                            if s.law_start[i].is_none() {
                                s.law_start[i] = a.law_start;
                            }
                        }
                    }
                    _ => {}
                }
                if to_log.send(m).is_err() {
                    break;
                }
            }
            drop(to_log);
            writer
                .join()
                .unwrap_or_else(|_| Err(AppError::Failed(anyhow::anyhow!("the log writer panicked"))))
        })
    };
    let agent_args = |i: usize, duration: Option<f64>| -> Vec<String> {
        let mut a: Vec<String> = vec![
            "agent".into(),
            args.scenario.clone(),
            "--id".into(),
            sc.agent_ids[i].clone(),
            "--mavlink".into(),
            format!("udpin:127.0.0.1:{}", client_base as usize + i),
            "--zenoh".into(),
            endpoint.clone(),
        ];
        if let Some(d) = duration {
            a.extend(["--duration".into(), num(d)]);
        }
        if args.loss > 0.0 || wall_delay > 0.0 {
            a.extend(["--loss".into(), num(args.loss), "--delay".into(), num(wall_delay)]);
        }
        a
    };
    let mut agents: Vec<Option<Proc>> = Vec::with_capacity(n);
    let mut statuses: Vec<Vec<serde_json::Value>> = vec![Vec::new(); n];
    for i in 0..n {
        let name = format!("agent {}", sc.agent_ids[i]);
        let log = stage.path(&format!("logs/agent-{}.log", sc.agent_ids[i]));
        agents.push(Some(spawn(exe, &agent_args(i, None), &log, &name)?));
    }
    let mut events = events.to_vec();
    let mut law_start: Vec<Option<f64>> = vec![None; n];
    let mut sim_t: f64;
    let truths: u64;
    let wall_limit = Duration::from_secs_f64((START_ALLOWANCE + sc.duration + 30.0) / args.speed + 30.0);
    let start = Instant::now();
    let mut failure: Option<String> = None;
    loop {
        std::thread::sleep(Duration::from_millis(5));
        {
            let s = seen.lock().unwrap_or_else(|e| e.into_inner());
            sim_t = s.sim_t;
            law_start.clone_from(&s.law_start);
        }
        for e in events.iter_mut().filter(|e| !e.done && sim_t >= e.t) {
            e.done = true;
            let id = &sc.agent_ids[e.agent];
            if e.kill {
                if let Some(mut p) = agents[e.agent].take() {
                    let _ = p.child.kill();
                    let s = p.child.wait().ok();
                    statuses[e.agent].push(json!({"killed_at": sim_t, "status": s.map(|s| s.to_string())}));
                    if !args.quiet {
                        eprintln!("killed agent {id} at t = {sim_t:.2} s");
                    }
                }
            } else if agents[e.agent].is_none() {
                // The rest of its law's time, counted from its first start.
                let rest = law_start[e.agent].map(|t0| (t0 + sc.duration - sim_t).max(1.0));
                let name = format!("agent {id}");
                let log = stage.path(&format!("logs/agent-{id}.restart.log"));
                agents[e.agent] = Some(spawn(exe, &agent_args(e.agent, rest), &log, &name)?);
                statuses[e.agent].push(json!({"restarted_at": sim_t}));
                if !args.quiet {
                    eprintln!("restarted agent {id} at t = {sim_t:.2} s");
                }
            }
        }
        for (i, slot) in agents.iter_mut().enumerate() {
            if let Some(p) = slot {
                if let Ok(Some(s)) = p.child.try_wait() {
                    statuses[i]
                        .push(json!({"exited_at": sim_t, "status": s.to_string(), "success": s.success()}));
                    if !s.success() {
                        failure.get_or_insert(format!("{} failed ({s})", p.name));
                    }
                    *slot = None;
                }
            }
        }
        let restarts_pending = events.iter().any(|e| !e.done && !e.kill);
        if agents.iter().all(Option::is_none) && !restarts_pending {
            break;
        }
        if interrupt::stopped() {
            failure = Some("interrupted".into());
            break;
        }
        if start.elapsed() > wall_limit {
            failure = Some(format!(
                "the fleet did not finish within {:.0} s of wall time (world clock at {sim_t:.1} s)",
                wall_limit.as_secs_f64()
            ));
            break;
        }
        if let Ok(Some(s)) = world.child.try_wait() {
            failure = Some(format!("the world exited early ({s})"));
            break;
        }
    }
    for p in agents.iter_mut().flatten() {
        p.stop(Duration::from_secs(3));
    }
    let world_status = world.stop(Duration::from_secs(10));
    // What was on the bus until the world stopped.
    std::thread::sleep(Duration::from_millis(50));
    recorder.close();
    stop_recording.store(true, Ordering::Relaxed);
    let log = recording
        .join()
        .map_err(|_| AppError::Failed(anyhow::anyhow!("the recorder stopped unexpectedly")))??;
    {
        let s = seen.lock().unwrap_or_else(|e| e.into_inner());
        sim_t = s.sim_t;
        truths = s.truths;
        law_start.clone_from(&s.law_start);
    }
    interrupt::cooperative(false);
    if interrupt::stopped() {
        interrupt::abandon();
    }
    let wall = start.elapsed().as_secs_f64();
    let mut fleet = json!({
        "scenario": sc.name,
        "speed": args.speed,
        "faults": {"loss": args.loss, "delay_ms": args.delay, "delay_wall_ms": wall_delay},
        "zenoh": endpoint,
        "mavlink_ports": {"client_base": client_base, "vehicle_base": vehicle_base},
        "agents": sc.agent_ids.iter().zip(&statuses).zip(&law_start).map(|((id, s), t0)| json!({
            "id": id, "law_start": t0, "events": s,
        })).collect::<Vec<_>>(),
        "world_status": world_status.map(|s| s.to_string()),
        "truth_messages": truths,
        "world_clock_end": sim_t,
        "wall_seconds": wall,
        "real_time_factor": sim_t / wall,
        "error": failure.clone(),
    });
    let write_fleet = |stage: &mut Staging, fleet: &serde_json::Value| -> Result<(), AppError> {
        let text = serde_json::to_string_pretty(fleet).context("cannot encode fleet.json")?;
        Ok(stage.write("fleet.json", format!("{text}\n").as_bytes())?)
    };
    if let Some(f) = failure {
        write_fleet(stage, &fleet)?;
        return Ok(Err(f));
    }
    log.finish()?;
    let world_json = std::fs::read(world_out.join(crate::mavlink_face::WORLD_FILE))
        .with_context(|| format!("the world wrote no world.json ({world_status:?})"))?;
    stage.write("world.json", &world_json)?;
    let replay_log = crate::replay::read(&log_path)?;
    let (replayed, summary) = crate::replay::write_into(&replay_log, stage)?;
    crate::replay::warn_not_started(&replay_log, &replayed);
    fleet["error"] = serde_json::Value::Null;
    write_fleet(stage, &fleet)?;
    Ok(Ok(summary))
}
