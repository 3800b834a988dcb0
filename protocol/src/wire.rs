//! The network form of the messages a remote joint exchanges (`docs/multi-host.md`): one tag
//! byte, then the message's own `#[repr(C)]` bytes exactly as on shared memory
//! (`docs/protocol.md` gives the layouts). Nothing is re-encoded, so a remote joint sees the
//! same bits as a local one, and the [`PROTOCOL_FINGERPRINT`](crate::PROTOCOL_FINGERPRINT)
//! that hosts compare on connect covers the wire too.
//!
//! | tag | message | frame bytes |
//! |---|---|---|
//! | 1 | `JointMeasurement` | 89 |
//! | 2 | `JointRestore` | 545 |
//! | 3 | `RunControl` | 17 |
//! | 4 | `JointCommand` | 953 |

use zerocopy::{FromBytes, Immutable, IntoBytes};

use crate::{JointCommand, JointMeasurement, JointRestore, RunControl};

/// A message that travels as its raw bytes: `zerocopy` proves at compile time that it has no
/// padding and that every bit pattern of its size is a value of it.
pub trait Wire: Copy + IntoBytes + FromBytes + Immutable {
    /// The frame's first byte.
    const TAG: u8;
}

impl Wire for JointMeasurement {
    const TAG: u8 = 1;
}
impl Wire for JointRestore {
    const TAG: u8 = 2;
}
impl Wire for RunControl {
    const TAG: u8 = 3;
}
impl Wire for JointCommand {
    const TAG: u8 = 4;
}

/// The longest frame (a command).
pub const MAX_FRAME: usize = 1 + std::mem::size_of::<JointCommand>();

/// A frame buffer on the stack: encoding allocates nothing.
pub type FrameBuffer = [u8; MAX_FRAME];

/// Writes `message`'s frame into `buffer`; returns the frame.
pub fn encode<'b, T: Wire>(message: &T, buffer: &'b mut FrameBuffer) -> &'b [u8] {
    let bytes = message.as_bytes();
    buffer[0] = T::TAG;
    buffer[1..1 + bytes.len()].copy_from_slice(bytes);
    &buffer[..1 + bytes.len()]
}

/// The tag of a frame (`None` for an empty one).
pub fn tag(frame: &[u8]) -> Option<u8> {
    frame.first().copied()
}

/// The length of `T`'s frame: its tag byte and its bytes.
pub const fn frame_len<T: Wire>() -> usize {
    1 + std::mem::size_of::<T>()
}

/// The message of a frame, if it is a `T` frame of the right length (any alignment).
pub fn decode<T: Wire>(frame: &[u8]) -> Option<T> {
    match frame.split_first() {
        Some((&tag, body)) if tag == T::TAG => T::read_from_bytes(body).ok(),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_carry_the_shared_memory_bytes_and_refuse_other_types_and_lengths() {
        let m =
            JointMeasurement { tick: 7, joint: 2, encoder_position_rad: 0.25, velocity_rad_s: f64::NAN, ..Default::default() };
        let mut buf = [0u8; MAX_FRAME];
        let frame = encode(&m, &mut buf).to_vec();
        assert_eq!(frame.len(), 89);
        assert_eq!(frame[0], 1);
        assert_eq!(&frame[1..9], &7u64.to_le_bytes());
        assert_eq!(&frame[25..33], &0.25f64.to_le_bytes());
        let back: JointMeasurement = decode(&frame).unwrap();
        assert_eq!((back.tick, back.joint, back.encoder_position_rad), (7, 2, 0.25));
        assert!(back.velocity_rad_s.is_nan());
        assert!(decode::<JointRestore>(&frame).is_none(), "another tag");
        assert!(decode::<JointMeasurement>(&frame[..88]).is_none(), "a short frame");
        let c = JointCommand { tick: 9, torque_nm: -1.5, ..Default::default() };
        let frame = encode(&c, &mut buf);
        assert_eq!(frame.len(), MAX_FRAME);
        assert_eq!(decode::<JointCommand>(frame).unwrap().torque_nm, -1.5);
        assert_eq!(tag(&[]), None);
    }
}
