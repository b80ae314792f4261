//! The paper's sensors: a 2D lidar and a camera on a yawing gimbal reading
//! the neighbours' markers, plus the target's state as it is published.
//! Each vehicle's sensors draw from their own seeded stream.
//!
//! **Lidar** (an RPLidar-like scanner in the body's xy plane): `beams`
//! rays at `360°/beams` spacing, one scan every `1/rate` s taken as
//! instantaneous. A ray returns the range to the nearest other vehicle it
//! hits, each vehicle a vertical cylinder of radius `body_radius` and
//! half-height `body_half_height` about its centre, between `range_min`
//! and `range_max`, plus `N(0, range_noise²)`; otherwise nothing (infinite
//! range).
//!
//! **Camera on a gimbal.** The gimbal, mounted at `mount` (body FLU, m),
//! keeps the camera level (it cancels the body's roll and pitch) and yaws
//! it, at most `gimbal_rate` rad/s, towards the yaw its vehicle's agent
//! asks for. The camera (optical frame: z forward, x right, y down) sees a
//! neighbour's marker, at `marker_offset` (m) above the neighbour's centre,
//! when it lies within the horizontal field of view `fov` (and
//! `fov · 3/4` vertically), between `range_min` and `range_max`, and the
//! detection does not drop out (probability `dropout`). A detection is the
//! marker's position in the optical frame with independent errors of
//! standard deviation `σ_lat = noise_base + noise_lateral · d` across and
//! `σ_depth = noise_base + noise_depth · d²` along the line of sight, at
//! distance `d` (m). It carries the gimbal's angles as read by its encoders,
//! so that the agent can transform it, eq. (image_transformation):
//! `ᵁx = ᵁ_bT · ᵇ_fT · ᶠ_CT · ᶜx`.

use nalgebra::{Rotation3, UnitQuaternion};
use rand::RngExt;
use rand_distr::StandardNormal;
use rand_pcg::Pcg64Mcg;

use crate::frames::{wrap_pi, yaw_of, Vec3};

/// Lidar parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LidarConfig {
    /// Scans per second (Hz), > 0.
    pub rate: f64,
    /// Rays per scan, ≥ 4.
    pub beams: usize,
    /// Least range (m), ≥ 0.
    pub range_min: f64,
    /// Largest range (m), > range_min.
    pub range_max: f64,
    /// Standard deviation of each range (m), ≥ 0.
    pub range_noise: f64,
}

impl Default for LidarConfig {
    /// The paper's lidar: 360°, 8 m, 5.5 Hz; one-degree rays and 1 cm
    /// range noise (an RPLidar A2's figures).
    fn default() -> Self {
        LidarConfig {
            rate: 5.5,
            beams: 360,
            range_min: 0.15,
            range_max: 8.0,
            range_noise: 0.01,
        }
    }
}

/// The shape other sensors see of a vehicle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyShape {
    /// Radius of the cylinder a lidar ray hits (m), > 0.
    pub body_radius: f64,
    /// Half-height of that cylinder (m), > 0.
    pub body_half_height: f64,
    /// Height of the marker above the vehicle's centre (m).
    pub marker_offset: f64,
}

impl Default for BodyShape {
    /// About a Typhoon H480: 0.3 m to the rotor tips, 0.15 m half-height,
    /// markers 0.1 m above the centre.
    fn default() -> Self {
        BodyShape {
            body_radius: 0.3,
            body_half_height: 0.15,
            marker_offset: 0.1,
        }
    }
}

/// Camera and gimbal parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraConfig {
    /// Frames per second (Hz), > 0.
    pub rate: f64,
    /// Horizontal field of view (rad), in (0, π).
    pub fov: f64,
    /// Least detection distance (m), ≥ 0.
    pub range_min: f64,
    /// Largest detection distance (m).
    pub range_max: f64,
    /// Error at zero distance (m), ≥ 0.
    pub noise_base: f64,
    /// Growth of the lateral error with distance (m/m), ≥ 0.
    pub noise_lateral: f64,
    /// Growth of the depth error with the square of distance (1/m), ≥ 0.
    pub noise_depth: f64,
    /// Probability that a visible marker is not detected, in [0, 1].
    pub dropout: f64,
    /// Largest gimbal yaw rate (rad/s), > 0.
    pub gimbal_rate: f64,
    /// Gimbal mount in the body frame (FLU, m).
    pub mount: Vec3,
    /// Standard deviation of the gimbal encoders' angles (rad), ≥ 0.
    pub encoder_noise: f64,
}

impl Default for CameraConfig {
    /// The paper's camera: 80° field of view on a gimbal that can turn all
    /// the way round; 30 Hz, detections to 8 m with errors of 5 mm + 0.5 %
    /// of the distance across and 5 mm + 1 % of d² along the line of sight
    /// (typical of ArUco pose estimates), 2 % dropouts, 90°/s of gimbal
    /// yaw, mounted as the Typhoon's CGO3 (0.16 m below the centre).
    fn default() -> Self {
        CameraConfig {
            rate: 30.0,
            fov: 80f64.to_radians(),
            range_min: 0.2,
            range_max: 8.0,
            noise_base: 0.005,
            noise_lateral: 0.005,
            noise_depth: 0.01,
            dropout: 0.02,
            gimbal_rate: 90f64.to_radians(),
            mount: Vec3::new(-0.026, 0.0, -0.162),
            encoder_noise: 0.0,
        }
    }
}

impl CameraConfig {
    /// Standard deviations (across, along) of a detection at `d` (m).
    #[inline]
    pub fn sigmas(&self, d: f64) -> (f64, f64) {
        (
            self.noise_base + self.noise_lateral * d,
            self.noise_base + self.noise_depth * d * d,
        )
    }
}

/// The target's state as each agent receives it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TargetFeedConfig {
    /// Messages per second (Hz), > 0.
    pub rate: f64,
    /// Standard deviation of each position component (m), ≥ 0.
    pub position_noise: f64,
    /// Standard deviation of each velocity component (m/s), ≥ 0.
    pub velocity_noise: f64,
}

impl Default for TargetFeedConfig {
    /// Known exactly, at the paper's 60 Hz.
    fn default() -> Self {
        TargetFeedConfig {
            rate: 60.0,
            position_noise: 0.0,
            velocity_noise: 0.0,
        }
    }
}

/// One lidar scan: range per ray (m, infinite where nothing returned),
/// ray `i` at angle `i · 2π / beams` from the body's x axis, counter-clockwise.
#[derive(Clone, Debug, PartialEq)]
pub struct LidarScan {
    /// Time of the scan (s).
    pub t: f64,
    /// Ranges (m).
    pub ranges: Vec<f64>,
}

/// One marker detection.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MarkerDetection {
    /// Time of the frame (s).
    pub t: f64,
    /// The marker's id: the index of the vehicle it is on.
    pub marker: usize,
    /// The marker in the camera's optical frame, ᶜx (m).
    pub position: Vec3,
    /// The camera's orientation relative to the body as the gimbal's
    /// encoders read it: roll, pitch, yaw (rad), the camera's level frame
    /// being `Rz(yaw) Ry(pitch) Rx(roll)` of the body's. Roll and pitch are
    /// the stabilisation's, yaw mostly the commanded slew.
    pub gimbal_roll: f64,
    /// See `gimbal_roll`.
    pub gimbal_pitch: f64,
    /// See `gimbal_roll`.
    pub gimbal_yaw: f64,
}

/// A received target state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TargetState {
    /// Time (s).
    pub t: f64,
    /// Position, ENU (m).
    pub position: Vec3,
    /// Velocity, ENU (m/s).
    pub velocity: Vec3,
}

/// A stabilised gimbal: its yaw relative to the body and its slew.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Gimbal {
    /// Yaw relative to the body (rad).
    pub yaw: f64,
    /// Commanded yaw relative to the body (rad).
    pub command: f64,
}

impl Gimbal {
    /// Slews towards the command for `dt` (s) at no more than `rate` (rad/s).
    #[inline]
    pub fn step(&mut self, dt: f64, rate: f64) {
        let e = wrap_pi(self.command - self.yaw);
        let max = rate * dt;
        self.yaw = wrap_pi(self.yaw + e.clamp(-max, max));
    }

    /// The camera's orientation relative to the body of attitude `q`
    /// (roll, pitch, yaw as the encoders read them) and its attitude in the
    /// world as the rotation from the optical frame.
    pub fn camera(&self, q: &UnitQuaternion<f64>) -> ([f64; 3], Rotation3<f64>) {
        // Level camera frame (FLU-like: x along the line of sight) in the
        // world: heading of the body plus the gimbal's yaw, no roll or pitch.
        let world_yaw = yaw_of(q) + self.yaw;
        let level = UnitQuaternion::from_axis_angle(&Vec3::z_axis(), world_yaw);
        let (roll, pitch, yaw) = (q.inverse() * level).euler_angles();
        ([roll, pitch, yaw], optical(&level))
    }
}

/// The rotation from the optical frame (z forward, x right, y down) of a
/// camera looking along the x axis of `look` (a FLU-like frame) to the world.
fn optical(look: &UnitQuaternion<f64>) -> Rotation3<f64> {
    // Optical axes in the look frame: x_opt = −y, y_opt = −z, z_opt = x.
    let m = nalgebra::Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
    look.to_rotation_matrix() * Rotation3::from_matrix_unchecked(m)
}

/// The transform of eq. (image_transformation) as an agent applies it:
/// the marker's position relative to the vehicle's centre in the local
/// (world) frame, from a detection, the vehicle's attitude estimate `q`,
/// the gimbal mount `mount` (body, m) and the marker height `marker_offset` (m).
pub fn detection_to_local(
    det: &MarkerDetection,
    q: &UnitQuaternion<f64>,
    mount: Vec3,
    marker_offset: f64,
) -> Vec3 {
    // ᶠ_C T: the gimbal's angles, then the optical axes.
    let f_c = UnitQuaternion::from_euler_angles(det.gimbal_roll, det.gimbal_pitch, det.gimbal_yaw);
    let m = nalgebra::Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
    let in_f = f_c * (Rotation3::from_matrix_unchecked(m) * det.position);
    // ᵇ_f T: the mount (a translation); ᵁ_b T: the attitude.
    let in_b = in_f + mount;
    q * in_b - Vec3::new(0.0, 0.0, marker_offset)
}

/// A vehicle's view of the world at one instant, for its sensors.
#[derive(Clone, Copy, Debug)]
pub struct Pose {
    /// Centre (ENU, m).
    pub position: Vec3,
    /// Attitude (FLU to ENU).
    pub attitude: UnitQuaternion<f64>,
}

/// The sine and cosine of every ray's angle in the body, `i · 2π / beams`,
/// computed once for the many scans of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct RayTable {
    sin_cos: Vec<(f64, f64)>,
}

impl RayTable {
    /// The table of a lidar of `beams` rays.
    pub fn new(beams: usize) -> Self {
        let step = std::f64::consts::TAU / beams as f64;
        RayTable {
            sin_cos: (0..beams).map(|i| (i as f64 * step).sin_cos()).collect(),
        }
    }
}

/// Fills `scan` (resized to the beam count once) with a scan by vehicle
/// `me` of the other vehicles in `poses`, the rays' directions from `rays`.
///
/// # Panics
/// If `rays` is not the table of `cfg`'s beam count.
#[allow(clippy::too_many_arguments)]
pub fn lidar_scan(
    cfg: &LidarConfig,
    rays: &RayTable,
    shape: &BodyShape,
    poses: &[Pose],
    me: usize,
    rng: &mut Pcg64Mcg,
    t: f64,
    scan: &mut LidarScan,
) {
    assert_eq!(
        rays.sin_cos.len(),
        cfg.beams,
        "lidar_scan: a ray table of another beam count"
    );
    scan.t = t;
    scan.ranges.clear();
    scan.ranges.resize(cfg.beams, f64::INFINITY);
    let own = poses[me];
    let reach = cfg.range_max + shape.body_radius;
    let n = cfg.beams;
    let step = std::f64::consts::TAU / n as f64;
    let axes = scan_axes(&own.attitude);
    for (j, other) in poses.iter().enumerate() {
        let rel = other.position - own.position;
        if j == me || rel.norm_squared() > reach * reach {
            continue;
        }
        // Only the rays whose bearing in the scan plane can meet the
        // cylinder: its angular half-width seen from here, widened for tilt
        // and one ray of margin, about its bearing.
        let b = own.attitude.inverse_transform_vector(&rel);
        let horizontal = b.xy().norm();
        let (first, count) = if horizontal <= shape.body_radius * 1.5 {
            (0, n)
        } else {
            let half = (shape.body_radius * 1.5 / horizontal).min(1.0).asin() + step;
            let centre = b.y.atan2(b.x);
            let lo = ((centre - half) / step).floor() as i64;
            let hi = ((centre + half) / step).ceil() as i64;
            (lo.rem_euclid(n as i64) as usize, ((hi - lo + 1) as usize).min(n))
        };
        for m in 0..count {
            let i = (first + m) % n;
            let (sin_a, cos_a) = rays.sin_cos[i];
            let d = ray_direction(&axes, sin_a, cos_a);
            if let Some(s) = ray_cylinder(own.position, d, other.position, shape) {
                let r = &mut scan.ranges[i];
                if s >= cfg.range_min && s <= cfg.range_max && s < *r {
                    *r = s;
                }
            }
        }
    }
    if cfg.range_noise > 0.0 {
        for r in scan.ranges.iter_mut().filter(|r| r.is_finite()) {
            let n: f64 = rng.sample(StandardNormal);
            *r = (*r + cfg.range_noise * n).max(0.0);
        }
    }
}

/// The body's x and y axes in the world: the scan plane.
#[inline]
fn scan_axes(attitude: &UnitQuaternion<f64>) -> (Vec3, Vec3) {
    (attitude * Vec3::x(), attitude * Vec3::y())
}

/// The world direction of the ray at angle `a` in the scan plane of
/// `axes`, with `sin_a` and `cos_a` its sine and cosine: `cos a x + sin a y`.
#[inline]
fn ray_direction(axes: &(Vec3, Vec3), sin_a: f64, cos_a: f64) -> Vec3 {
    axes.0 * cos_a + axes.1 * sin_a
}

/// Distance along the unit ray `o + s d` to a vertical cylinder about `c`.
fn ray_cylinder(o: Vec3, d: Vec3, c: Vec3, shape: &BodyShape) -> Option<f64> {
    let (ox, oy) = (o.x - c.x, o.y - c.y);
    let a = d.x * d.x + d.y * d.y;
    if a < 1e-12 {
        return None;
    }
    let b = 2.0 * (ox * d.x + oy * d.y);
    let cc = ox * ox + oy * oy - shape.body_radius * shape.body_radius;
    let disc = b * b - 4.0 * a * cc;
    if disc < 0.0 {
        return None;
    }
    let s = (-b - disc.sqrt()) / (2.0 * a);
    if s < 0.0 {
        return None;
    }
    let z = o.z + s * d.z - c.z;
    (z.abs() <= shape.body_half_height).then_some(s)
}

/// A camera frame by vehicle `me` with gimbal `gimbal`: the detection of
/// marker `marker` (on vehicle `marker`), if it is seen.
#[allow(clippy::too_many_arguments)]
pub fn camera_detect(
    cfg: &CameraConfig,
    shape: &BodyShape,
    poses: &[Pose],
    me: usize,
    gimbal: &Gimbal,
    marker: usize,
    rng: &mut Pcg64Mcg,
    t: f64,
) -> Option<MarkerDetection> {
    let own = poses[me];
    let cam = own.position + own.attitude * cfg.mount;
    let ([roll, pitch, yaw], r_opt) = gimbal.camera(&own.attitude);
    let target = poses[marker].position + Vec3::new(0.0, 0.0, shape.marker_offset);
    let x = r_opt.inverse() * (target - cam);
    let d = x.norm();
    // Draws happen whether or not the marker is seen, so a vehicle's
    // stream does not depend on what it sees.
    let n: [f64; 4] = std::array::from_fn(|_| rng.sample(StandardNormal));
    let u: f64 = rng.random();
    if x.z <= 0.0 || d < cfg.range_min || d > cfg.range_max || u < cfg.dropout {
        return None;
    }
    let half_h = cfg.fov / 2.0;
    let half_v = cfg.fov * 0.375;
    if x.x.atan2(x.z).abs() > half_h || x.y.atan2(x.z).abs() > half_v {
        return None;
    }
    let (s_lat, s_depth) = cfg.sigmas(d);
    // Errors across (x, y) and along (z) the line of sight, which is
    // nearly the optical axis inside the field of view.
    let los = x / d;
    let across1 = Vec3::new(1.0, 0.0, 0.0) - los * los.x;
    let across1 = across1.normalize();
    let across2 = los.cross(&across1);
    let noisy = x + across1 * (s_lat * n[0]) + across2 * (s_lat * n[1]) + los * (s_depth * n[2]);
    Some(MarkerDetection {
        t,
        marker,
        position: noisy,
        gimbal_roll: roll,
        gimbal_pitch: pitch,
        gimbal_yaw: yaw + cfg.encoder_noise * n[3],
    })
}

/// The target's state as received, with the feed's noise.
pub fn target_message(cfg: &TargetFeedConfig, rng: &mut Pcg64Mcg, t: f64, p: Vec3, v: Vec3) -> TargetState {
    let mut noise = |s: f64| {
        if s > 0.0 {
            let n: [f64; 3] = std::array::from_fn(|_| rng.sample(StandardNormal));
            Vec3::new(n[0], n[1], n[2]) * s
        } else {
            Vec3::zeros()
        }
    };
    TargetState {
        t,
        position: p + noise(cfg.position_noise),
        velocity: v + noise(cfg.velocity_noise),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// The first vehicle's scan at t = 0 with a ray table of its own.
    fn scan_from_the_first(
        cfg: &LidarConfig,
        shape: &BodyShape,
        poses: &[Pose],
        rng: &mut Pcg64Mcg,
        scan: &mut LidarScan,
    ) {
        lidar_scan(cfg, &RayTable::new(cfg.beams), shape, poses, 0, rng, 0.0, scan);
    }

    fn level(p: Vec3, yaw: f64) -> Pose {
        Pose {
            position: p,
            attitude: UnitQuaternion::from_axis_angle(&Vec3::z_axis(), yaw),
        }
    }

    #[test]
    fn lidar_sees_a_neighbour_at_its_bearing_and_surface_range() {
        let cfg = LidarConfig {
            range_noise: 0.0,
            ..LidarConfig::default()
        };
        let shape = BodyShape::default();
        // Me facing north (yaw 90°), the neighbour 3 m to the east: bearing −90° in body.
        let poses = [
            level(Vec3::new(0.0, 0.0, 4.0), 90f64.to_radians()),
            level(Vec3::new(3.0, 0.0, 4.0), 0.0),
        ];
        let mut rng = Pcg64Mcg::seed_from_u64(1);
        let mut scan = LidarScan {
            t: 0.0,
            ranges: vec![],
        };
        scan_from_the_first(&cfg, &shape, &poses, &mut rng, &mut scan);
        let (i, r) = scan
            .ranges
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .unwrap();
        assert!((r - 2.7).abs() < 1e-9, "range {r}");
        assert_eq!(i, 270);
        let hits = scan.ranges.iter().filter(|r| r.is_finite()).count();
        // 0.3 m radius at 3 m subtends about 11.5°.
        assert!((9..=13).contains(&hits), "{hits} rays hit");
    }

    /// The scan visits only the rays that can meet each cylinder: it must
    /// equal every ray tested against every vehicle.
    #[test]
    fn the_windowed_scan_equals_testing_every_ray() {
        use rand::RngExt;
        let cfg = LidarConfig {
            range_noise: 0.0,
            ..LidarConfig::default()
        };
        let shape = BodyShape::default();
        let mut rng = Pcg64Mcg::seed_from_u64(9);
        let mut scan = LidarScan {
            t: 0.0,
            ranges: vec![],
        };
        for _ in 0..200 {
            let q = UnitQuaternion::from_euler_angles(
                rng.random_range(-0.3..0.3),
                rng.random_range(-0.3..0.3),
                rng.random_range(-3.2..3.2),
            );
            let mut poses = vec![Pose {
                position: Vec3::new(0.0, 0.0, 4.0),
                attitude: q,
            }];
            for _ in 0..4 {
                poses.push(level(
                    Vec3::new(
                        rng.random_range(-6.0..6.0),
                        rng.random_range(-6.0..6.0),
                        4.0 + rng.random_range(-0.2..0.2),
                    ),
                    0.0,
                ));
            }
            scan_from_the_first(&cfg, &shape, &poses, &mut rng, &mut scan);
            for (i, &r) in scan.ranges.iter().enumerate() {
                let a = i as f64 * (std::f64::consts::TAU / cfg.beams as f64);
                let d = ray_direction(&scan_axes(&q), a.sin(), a.cos());
                assert!((d - q * Vec3::new(a.cos(), a.sin(), 0.0)).norm() < 1e-15);
                let want = poses[1..]
                    .iter()
                    .filter_map(|p| ray_cylinder(poses[0].position, d, p.position, &shape))
                    .filter(|s| *s >= cfg.range_min && *s <= cfg.range_max)
                    .fold(f64::INFINITY, f64::min);
                assert_eq!(r, want, "ray {i}");
            }
        }
    }

    #[test]
    fn a_neighbour_beyond_range_or_above_the_scan_plane_is_not_seen() {
        let cfg = LidarConfig::default();
        let shape = BodyShape::default();
        let mut rng = Pcg64Mcg::seed_from_u64(1);
        let mut scan = LidarScan {
            t: 0.0,
            ranges: vec![],
        };
        for other in [Vec3::new(9.0, 0.0, 4.0), Vec3::new(2.0, 0.0, 5.0)] {
            let poses = [level(Vec3::new(0.0, 0.0, 4.0), 0.0), level(other, 0.0)];
            scan_from_the_first(&cfg, &shape, &poses, &mut rng, &mut scan);
            assert!(scan.ranges.iter().all(|r| r.is_infinite()), "{other}");
        }
    }

    /// Through every frame of eq. (image_transformation), a detection made
    /// from a tilted vehicle with a yawed gimbal comes back as the true
    /// relative position.
    #[test]
    fn a_noise_free_detection_transforms_back_to_the_true_relative_position() {
        let cfg = CameraConfig {
            noise_base: 0.0,
            noise_lateral: 0.0,
            noise_depth: 0.0,
            dropout: 0.0,
            ..CameraConfig::default()
        };
        let shape = BodyShape::default();
        let q = UnitQuaternion::from_euler_angles(0.1, -0.15, 0.4);
        let me = Pose {
            position: Vec3::new(1.0, 1.0, 4.0),
            attitude: q,
        };
        let other = level(Vec3::new(3.0, 2.5, 4.2), 0.0);
        let bearing = (2.5 - 1.0f64).atan2(3.0 - 1.0);
        let gimbal = Gimbal {
            yaw: wrap_pi(bearing - yaw_of(&q)),
            command: 0.0,
        };
        let mut rng = Pcg64Mcg::seed_from_u64(2);
        let det = camera_detect(&cfg, &shape, &[me, other], 0, &gimbal, 1, &mut rng, 0.0).expect("seen");
        let rel = detection_to_local(&det, &q, cfg.mount, shape.marker_offset);
        assert!((rel - (other.position - me.position)).norm() < 1e-9, "{rel}");
        // Looking the other way it is not seen.
        let away = Gimbal {
            yaw: gimbal.yaw + std::f64::consts::PI,
            command: 0.0,
        };
        assert!(camera_detect(&cfg, &shape, &[me, other], 0, &away, 1, &mut rng, 0.0).is_none());
    }

    #[test]
    fn detection_errors_grow_with_distance_as_configured() {
        let cfg = CameraConfig {
            dropout: 0.0,
            ..CameraConfig::default()
        };
        let shape = BodyShape {
            marker_offset: 0.0,
            ..BodyShape::default()
        };
        let mut rng = Pcg64Mcg::seed_from_u64(3);
        for d in [1.0, 5.0] {
            let me = level(Vec3::new(0.0, 0.0, 4.0 - cfg.mount.z), 0.0);
            let other = level(Vec3::new(d + cfg.mount.x, 0.0, 4.0), 0.0);
            let g = Gimbal::default();
            let n = 4000;
            let mut sq = 0.0;
            for _ in 0..n {
                let det = camera_detect(&cfg, &shape, &[me, other], 0, &g, 1, &mut rng, 0.0).unwrap();
                sq += (det.position.z - d).powi(2);
            }
            let sd = (sq / n as f64).sqrt();
            let want = cfg.sigmas(d).1;
            assert!((sd - want).abs() < 0.1 * want, "d = {d}: sd {sd}, want {want}");
        }
    }

    #[test]
    fn the_gimbal_slews_no_faster_than_its_rate() {
        let mut g = Gimbal {
            yaw: 0.0,
            command: 2.0,
        };
        g.step(0.5, 1.0);
        assert!((g.yaw - 0.5).abs() < 1e-12);
        for _ in 0..10 {
            g.step(0.5, 1.0);
        }
        assert!((g.yaw - 2.0).abs() < 1e-12);
    }
}
