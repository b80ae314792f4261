//! PX4's MAVLink conventions that both ends of the link share: the custom
//! mode encoding of HEARTBEAT and MAV_CMD_DO_SET_MODE, the velocity-only
//! type mask of SET_POSITION_TARGET_LOCAL_NED, and a thread that receives
//! messages from a connection into a channel.
//!
//! PX4 packs its mode into HEARTBEAT's `custom_mode` as
//! `main << 16 | sub << 24`; MAV_CMD_DO_SET_MODE takes the same two numbers
//! as param2 (main) and param3 (sub), with param1's
//! MAV_MODE_FLAG_CUSTOM_MODE_ENABLED bit set.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver};
use std::sync::Arc;
use std::time::{Duration, Instant};

use mavlink::dialects::common::{MavMessage, PositionTargetTypemask};
use mavlink::error::MessageReadError;
use mavlink::{Connection, MavConnection, MavHeader};

/// PX4 main mode POSCTL.
pub const MAIN_POSCTL: u8 = 3;
/// PX4 main mode AUTO.
pub const MAIN_AUTO: u8 = 4;
/// PX4 main mode OFFBOARD.
pub const MAIN_OFFBOARD: u8 = 6;
/// PX4 AUTO sub mode TAKEOFF.
pub const SUB_TAKEOFF: u8 = 2;
/// PX4 AUTO sub mode LOITER (hold).
pub const SUB_LOITER: u8 = 3;

/// A PX4 mode as its (main, sub) pair.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Px4Mode {
    /// Main mode.
    pub main: u8,
    /// Sub mode (0 for none).
    pub sub: u8,
}

impl Px4Mode {
    /// POSCTL.
    pub const POSCTL: Px4Mode = Px4Mode {
        main: MAIN_POSCTL,
        sub: 0,
    };
    /// AUTO.TAKEOFF.
    pub const TAKEOFF: Px4Mode = Px4Mode {
        main: MAIN_AUTO,
        sub: SUB_TAKEOFF,
    };
    /// AUTO.LOITER, PX4's hold.
    pub const HOLD: Px4Mode = Px4Mode {
        main: MAIN_AUTO,
        sub: SUB_LOITER,
    };
    /// OFFBOARD.
    pub const OFFBOARD: Px4Mode = Px4Mode {
        main: MAIN_OFFBOARD,
        sub: 0,
    };

    /// HEARTBEAT's `custom_mode`: main mode in bits 16-23, sub mode in 24-31.
    pub fn custom_mode(self) -> u32 {
        (self.main as u32) << 16 | (self.sub as u32) << 24
    }

    /// The mode a HEARTBEAT's `custom_mode` encodes.
    pub fn from_custom_mode(custom_mode: u32) -> Self {
        Px4Mode {
            main: (custom_mode >> 16) as u8,
            sub: (custom_mode >> 24) as u8,
        }
    }

    /// PX4's name of the mode.
    pub fn name(self) -> String {
        match (self.main, self.sub) {
            (MAIN_POSCTL, _) => "POSCTL".into(),
            (MAIN_AUTO, SUB_TAKEOFF) => "AUTO.TAKEOFF".into(),
            (MAIN_AUTO, SUB_LOITER) => "AUTO.LOITER".into(),
            (MAIN_OFFBOARD, _) => "OFFBOARD".into(),
            (m, s) => format!("main {m} sub {s}"),
        }
    }
}

/// MAV_CMD_COMPONENT_ARM_DISARM's param2 that forces a disarm in the air.
pub const FORCE_DISARM: f32 = 21196.0;

/// The type mask of a velocity-only setpoint: position, acceleration, yaw
/// and yaw rate ignored (PX4's 0x0DC7).
pub fn velocity_only_mask() -> PositionTargetTypemask {
    PositionTargetTypemask::POSITION_TARGET_TYPEMASK_X_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Y_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Z_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AX_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AY_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AZ_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
}

/// Whether a type mask has the velocity used and the position ignored
/// (acceleration, yaw and yaw rate are not looked at).
pub fn is_velocity_setpoint(mask: PositionTargetTypemask) -> bool {
    let pos = PositionTargetTypemask::POSITION_TARGET_TYPEMASK_X_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Y_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Z_IGNORE;
    let vel = PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VX_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VY_IGNORE
        | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VZ_IGNORE;
    mask.contains(pos) && !mask.intersects(vel)
}

/// A received message and when it arrived.
pub struct Received {
    /// Its header.
    pub header: MavHeader,
    /// The message.
    pub message: MavMessage,
    /// Arrival (wall clock).
    pub at: Instant,
}

/// Receives from `conn` on a thread of its own into the returned channel
/// until `stop` is set or the channel is dropped. Messages that do not
/// parse (other dialects, corruption) are skipped; the connection's read
/// timeout, if it has one, lets the thread notice `stop`.
pub fn spawn_receiver(conn: Arc<Connection<MavMessage>>, stop: Arc<AtomicBool>) -> Receiver<Received> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        while !stop.load(Ordering::Relaxed) {
            match conn.recv() {
                Ok((header, message)) => {
                    let r = Received {
                        header,
                        message,
                        at: Instant::now(),
                    };
                    if tx.send(r).is_err() {
                        return;
                    }
                }
                Err(MessageReadError::Io(e))
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) => {}
                // A refused datagram (nobody listening yet), a parse error:
                // keep receiving, without spinning on a persistent error.
                Err(_) => std::thread::sleep(Duration::from_millis(1)),
            }
        }
    });
    rx
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn custom_modes_are_encoded_as_px4_packs_them() {
        assert_eq!(Px4Mode::OFFBOARD.custom_mode(), 6 << 16);
        assert_eq!(Px4Mode::POSCTL.custom_mode(), 3 << 16);
        assert_eq!(Px4Mode::HOLD.custom_mode(), 4 << 16 | 3 << 24);
        assert_eq!(Px4Mode::TAKEOFF.custom_mode(), 4 << 16 | 2 << 24);
        for m in [
            Px4Mode::OFFBOARD,
            Px4Mode::POSCTL,
            Px4Mode::HOLD,
            Px4Mode::TAKEOFF,
        ] {
            assert_eq!(Px4Mode::from_custom_mode(m.custom_mode()), m);
        }
        assert_eq!(Px4Mode::HOLD.name(), "AUTO.LOITER");
    }

    #[test]
    fn the_velocity_mask_is_px4s_and_is_recognised_as_velocity_only() {
        assert_eq!(velocity_only_mask().bits(), 0x0DC7);
        assert!(is_velocity_setpoint(velocity_only_mask()));
        // Position used: not a velocity setpoint.
        assert!(!is_velocity_setpoint(
            velocity_only_mask() - PositionTargetTypemask::POSITION_TARGET_TYPEMASK_X_IGNORE
        ));
        // Velocity ignored: not one either.
        assert!(!is_velocity_setpoint(
            velocity_only_mask() | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VZ_IGNORE
        ));
    }
}
