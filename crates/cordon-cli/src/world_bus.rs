//! `cordon world`'s side of the data bus (the `zenoh` feature): the
//! simulated sensors of every vehicle and the target feed, published at
//! their rates of simulation time, the ground truth at the law's rate, and
//! the agents' gimbal commands taken in (keys and layouts: [`crate::bus`]).
//!
//! The sensors are the ones `cordon run` simulates for a vehicle scenario
//! (`cordon_vehicle::sensors`): the lidar scan, the camera's marker
//! detections of the vehicle's graph neighbours through its gimbal, and the
//! target's state with the feed's noise, each vehicle with its own seeded
//! stream. A scenario without a camera has none on the bus: its agents share
//! their own states instead (docs/bus.md).

use std::sync::mpsc::{channel, Receiver};

use cordon_core::formation::Formation;
use cordon_vehicle::frames::Vec3;
use cordon_vehicle::sensors::{camera_detect, lidar_scan, target_message, Gimbal, LidarScan, Pose, RayTable};
use cordon_vehicle::world::WorldConfig;
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

use crate::app::AppError;
use crate::bus::{
    self, CameraMsg, Detection, GimbalMsg, Keys, LidarMsg, TargetMsg, Topic, Truth, VehicleTruth,
};
use crate::zbus::{Bus, Incoming, Publisher};

/// A periodic event of simulation time.
#[derive(Clone, Copy, Debug)]
struct Every {
    period: f64,
    next: f64,
}

impl Every {
    fn new(rate: f64) -> Self {
        Every {
            period: 1.0 / rate,
            next: 0.0,
        }
    }

    fn due(&mut self, t: f64) -> bool {
        if t + 1e-9 >= self.next {
            self.next = ((t / self.period).floor() + 1.0) * self.period;
            true
        } else {
            false
        }
    }
}

struct Sensed {
    target: Publisher,
    lidar: Publisher,
    camera: Publisher,
    rng: Pcg64Mcg,
    gimbal: Gimbal,
    scan: LidarScan,
}

/// The world's publishers and sensor state.
pub struct WorldBus {
    bus: Bus,
    truth: Publisher,
    vehicles: Vec<Sensed>,
    ids: Vec<String>,
    keys: Keys,
    gimbals_in: Receiver<Incoming>,
    truth_clock: Every,
    target_clock: Every,
    lidar_clock: Option<Every>,
    /// The lidar's ray directions, with the lidar.
    rays: Option<RayTable>,
    camera_clock: Option<Every>,
    published: u64,
}

impl WorldBus {
    /// Listens on `bus` (opened as a router) and declares the publishers
    /// of `ids`' vehicles.
    pub fn new(mut bus: Bus, keys: Keys, ids: &[String], cfg: &WorldConfig) -> Result<Self, AppError> {
        let (tx, gimbals_in) = channel();
        bus.subscribe(&format!("{}/agent/*/gimbal", keys.prefix()), tx)?;
        let vehicles = ids
            .iter()
            .enumerate()
            .map(|(k, id)| {
                Ok(Sensed {
                    target: bus.publisher(keys.target(id))?,
                    lidar: bus.publisher(keys.lidar(id))?,
                    camera: bus.publisher(keys.camera(id))?,
                    rng: Pcg64Mcg::seed_from_u64(
                        cfg.seed ^ (0x5EED_0000_0000 + k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
                    ),
                    gimbal: Gimbal::default(),
                    scan: LidarScan {
                        t: 0.0,
                        ranges: Vec::new(),
                    },
                })
            })
            .collect::<Result<Vec<_>, AppError>>()?;
        Ok(WorldBus {
            truth: bus.publisher(keys.truth())?,
            bus,
            vehicles,
            ids: ids.to_vec(),
            keys,
            gimbals_in,
            truth_clock: Every::new(cfg.law_rate),
            target_clock: Every::new(cfg.target_feed.rate),
            lidar_clock: cfg.lidar.map(|l| Every::new(l.rate)),
            rays: cfg.lidar.map(|l| RayTable::new(l.beams)),
            camera_clock: cfg.camera.map(|c| Every::new(c.rate)),
            published: 0,
        })
    }

    /// One physics tick at simulation time `t` (s), of length `h` (s):
    /// takes the gimbal commands in, slews the gimbals, and publishes what
    /// is due. `poses` (and what `vehicles` makes, when the truth is due)
    /// are every vehicle's, in scenario order.
    #[allow(clippy::too_many_arguments)]
    pub fn tick(
        &mut self,
        t: f64,
        h: f64,
        cfg: &WorldConfig,
        formation: &Formation,
        poses: &[Pose],
        vehicles: impl FnOnce() -> Vec<VehicleTruth>,
        target: (Vec3, Vec3),
        wind: Vec3,
    ) {
        while let Ok(m) = self.gimbals_in.try_recv() {
            if let (Some((Topic::Gimbal, id)), Ok(g)) =
                (self.keys.parse(&m.key), bus::decode::<GimbalMsg>(&m.payload))
            {
                if let Some(k) = self.ids.iter().position(|i| i == id) {
                    if g.yaw.is_finite() {
                        self.vehicles[k].gimbal.command = g.yaw;
                    }
                }
            }
        }
        if let Some(c) = &cfg.camera {
            for v in &mut self.vehicles {
                v.gimbal.step(h, c.gimbal_rate);
            }
        }
        let (xt, vt) = target;
        if self.truth_clock.due(t) {
            let truth = Truth {
                t,
                target_position: bus::array(xt),
                target_velocity: bus::array(vt),
                vehicles: vehicles(),
                wind: bus::array(wind),
            };
            self.truth.put(bus::encode(&truth));
            self.published += 1;
        }
        let target_due = self.target_clock.due(t);
        let lidar_due = self.lidar_clock.as_mut().is_some_and(|c| c.due(t));
        let camera_due = self.camera_clock.as_mut().is_some_and(|c| c.due(t));
        for (k, v) in self.vehicles.iter_mut().enumerate() {
            if target_due {
                let m = target_message(&cfg.target_feed, &mut v.rng, t, xt, vt);
                v.target.put(bus::encode(&TargetMsg::from(&m)));
                self.published += 1;
            }
            if lidar_due {
                if let (Some(l), Some(rays)) = (&cfg.lidar, &self.rays) {
                    lidar_scan(l, rays, &cfg.shape, poses, k, &mut v.rng, t, &mut v.scan);
                    v.lidar.put(bus::encode(&LidarMsg::from(&v.scan)));
                    self.published += 1;
                }
            }
            if camera_due {
                if let Some(c) = &cfg.camera {
                    let detections = formation
                        .neighbour_ids(k)
                        .iter()
                        .filter_map(|j| {
                            camera_detect(c, &cfg.shape, poses, k, &v.gimbal, j as usize, &mut v.rng, t)
                        })
                        .map(|d| Detection::of(&d, &self.ids))
                        .collect();
                    v.camera.put(bus::encode(&CameraMsg {
                        t,
                        gimbal_yaw: v.gimbal.yaw,
                        detections,
                    }));
                    self.published += 1;
                }
            }
        }
    }

    /// Messages published so far.
    pub fn published(&self) -> u64 {
        self.published
    }

    /// Closes the session.
    pub fn close(self) {
        self.bus.close();
    }
}
