//! Frames sealed per incarnation: every `down` and `up` frame of a remote joint carries a
//! sequence number and a message authentication code keyed for the agent's current
//! incarnation, so that a peer which can reach the zenoh keys (any peer on `--insecure` or
//! loopback endpoints; with certificates, the access control already keeps others off them)
//! can neither forge, alter, replay nor reflect a frame.
//!
//! - **Key.** Each joint's gate draws a 32-byte secret at the start of the run (never sent).
//!   Incarnation `token` of joint `j` gets [`incarnation_key`] = HMAC-SHA256(secret,
//!   `"mrm incarnation" || j || token`); the supervisor sends it in the spawn order to the
//!   joint's host only, whose daemon hands it to the agent through its environment
//!   ([`KEY_ENV`]). A new incarnation has a new key: frames of an old one fail the check.
//! - **Seal.** The frame's zenoh attachment is [`ATTACHMENT_LEN`] bytes: the sender's sequence
//!   number (u64, little-endian, from 1, per direction) and the first [`TAG_LEN`] bytes of
//!   HMAC-SHA256(key, direction || sequence || frame). The direction byte keeps a down frame
//!   from being sent back up as an up frame.
//! - **Open.** The receiver checks the length, the code (in constant time, `hmac`'s
//!   `verify_truncated_left`) and that the sequence number is above the last one accepted
//!   (replays and reordered copies are refused). A refusal names its [`Refusal`].
//!
//! Cost: one HMAC-SHA256 over at most 953 + 9 bytes per frame, no allocation (the keyed state
//! is copied, not rebuilt).

use hmac::{Hmac, Mac};
use sha2::Sha256;

type HmacSha256 = Hmac<Sha256>;

/// The length of a key.
pub const KEY_LEN: usize = 32;
/// The length of the truncated code in a seal.
pub const TAG_LEN: usize = 16;
/// The length of a frame's attachment: sequence number and code.
pub const ATTACHMENT_LEN: usize = 8 + TAG_LEN;

/// The environment variable that carries the incarnation's key (hex) to a remote agent (set by
/// the daemon; the argv is readable by every user of the machine).
pub const KEY_ENV: &str = "MRM_AGENT_KEY";

/// A 32-byte key (a joint's secret, or an incarnation's key).
pub type Key = [u8; KEY_LEN];

/// An attachment: sequence number and truncated code.
pub type Seal = [u8; ATTACHMENT_LEN];

/// Which way a frame travels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// Gateway -> agent (restores, measurements, controls).
    Down,
    /// Agent -> gateway (commands).
    Up,
}

impl Direction {
    fn byte(self) -> u8 {
        match self {
            Direction::Down => b'd',
            Direction::Up => b'u',
        }
    }
}

/// Why a frame was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// No attachment, or one of another length.
    #[error("no seal")]
    Unsealed,
    /// The code does not match (another key, or altered bytes).
    #[error("a seal that does not match")]
    BadSeal,
    /// A sequence number at or below the last one accepted (a replay).
    #[error("a replayed sequence number")]
    Replayed,
}

/// A fresh random secret (the operating system's generator through `rand`).
pub fn random_key() -> Key {
    use rand::RngCore;
    let mut key = [0u8; KEY_LEN];
    rand::rng().fill_bytes(&mut key);
    key
}

/// The key of incarnation `token` of joint `joint`, from the joint's secret.
pub fn incarnation_key(secret: &Key, joint: usize, token: u64) -> Key {
    let mut mac = HmacSha256::new_from_slice(secret).expect("HMAC takes any key length");
    mac.update(b"mrm incarnation");
    mac.update(&(joint as u64).to_le_bytes());
    mac.update(&token.to_le_bytes());
    mac.finalize().into_bytes().into()
}

/// `key` as 64 lower-case hex digits.
pub fn to_hex(key: &Key) -> String {
    key.iter().map(|b| format!("{b:02x}")).collect()
}

/// A key from 64 hex digits.
pub fn from_hex(text: &str) -> Option<Key> {
    let text = text.trim();
    if text.len() != 2 * KEY_LEN || !text.is_ascii() {
        return None;
    }
    let mut key = [0u8; KEY_LEN];
    for (i, byte) in key.iter_mut().enumerate() {
        *byte = u8::from_str_radix(&text[2 * i..2 * i + 2], 16).ok()?;
    }
    Some(key)
}

fn keyed(key: &Key) -> HmacSha256 {
    HmacSha256::new_from_slice(key).expect("HMAC takes any key length")
}

fn code(keyed: &HmacSha256, direction: Direction, sequence: u64, frame: &[u8]) -> HmacSha256 {
    let mut mac = keyed.clone();
    mac.update(&[direction.byte()]);
    mac.update(&sequence.to_le_bytes());
    mac.update(frame);
    mac
}

/// Seals the frames one side sends in one direction.
#[derive(Clone)]
pub struct Sealer {
    keyed: HmacSha256,
    direction: Direction,
    sequence: u64,
}

impl Sealer {
    /// A sealer for `direction` under `key`, its first sequence number 1.
    pub fn new(key: &Key, direction: Direction) -> Sealer {
        Sealer { keyed: keyed(key), direction, sequence: 0 }
    }

    /// The attachment of `frame` (the next sequence number).
    pub fn seal(&mut self, frame: &[u8]) -> Seal {
        self.sequence += 1;
        let tag = code(&self.keyed, self.direction, self.sequence, frame).finalize().into_bytes();
        let mut seal = [0u8; ATTACHMENT_LEN];
        seal[..8].copy_from_slice(&self.sequence.to_le_bytes());
        seal[8..].copy_from_slice(&tag[..TAG_LEN]);
        seal
    }
}

/// Checks the frames one side receives from one direction.
#[derive(Clone)]
pub struct Opener {
    keyed: HmacSha256,
    direction: Direction,
    last: u64,
}

impl Opener {
    /// An opener for `direction` under `key` that has accepted nothing yet.
    pub fn new(key: &Key, direction: Direction) -> Opener {
        Opener { keyed: keyed(key), direction, last: 0 }
    }

    /// Accepts `frame` with `attachment` if it is sealed under this key, in this direction,
    /// with a sequence number above the last one accepted.
    pub fn open(&mut self, frame: &[u8], attachment: Option<&[u8]>) -> Result<(), Refusal> {
        let Some(seal) = attachment.filter(|a| a.len() == ATTACHMENT_LEN) else { return Err(Refusal::Unsealed) };
        let sequence = u64::from_le_bytes(seal[..8].try_into().expect("8 bytes"));
        code(&self.keyed, self.direction, sequence, frame).verify_truncated_left(&seal[8..]).map_err(|_| Refusal::BadSeal)?;
        if sequence <= self.last {
            return Err(Refusal::Replayed);
        }
        self.last = sequence;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sealed_frame_opens_once_and_only_under_its_key_and_direction() {
        let secret = random_key();
        let key = incarnation_key(&secret, 1, 42);
        let mut sealer = Sealer::new(&key, Direction::Down);
        let mut opener = Opener::new(&key, Direction::Down);
        let frame = b"\x01measurement bytes";
        let seal = sealer.seal(frame);
        assert_eq!(&seal[..8], &1u64.to_le_bytes());
        assert_eq!(opener.open(frame, Some(&seal)), Ok(()));
        assert_eq!(opener.open(frame, Some(&seal)), Err(Refusal::Replayed), "the same frame again");
        let second = sealer.seal(frame);
        // An altered byte, another incarnation's key, the other direction, no seal, a short one.
        let mut altered = *frame;
        altered[3] ^= 1;
        assert_eq!(opener.clone().open(&altered, Some(&second)), Err(Refusal::BadSeal));
        let other = incarnation_key(&secret, 1, 43);
        assert_eq!(Opener::new(&other, Direction::Down).open(frame, Some(&second)), Err(Refusal::BadSeal));
        assert_eq!(Opener::new(&key, Direction::Up).open(frame, Some(&second)), Err(Refusal::BadSeal));
        assert_eq!(opener.open(frame, None), Err(Refusal::Unsealed));
        assert_eq!(opener.open(frame, Some(&second[..20])), Err(Refusal::Unsealed));
        // A forged sequence number (a jump to skip ahead) breaks the code.
        let mut forged = second;
        forged[..8].copy_from_slice(&u64::MAX.to_le_bytes());
        assert_eq!(opener.open(frame, Some(&forged)), Err(Refusal::BadSeal));
        assert_eq!(opener.open(frame, Some(&second)), Ok(()), "the genuine second frame still opens");
    }

    #[test]
    fn incarnation_keys_differ_per_joint_token_and_secret_and_read_back_from_hex() {
        let (s, t) = (random_key(), random_key());
        assert_ne!(s, t);
        let k = incarnation_key(&s, 0, 7);
        assert_eq!(k, incarnation_key(&s, 0, 7));
        for other in [incarnation_key(&s, 1, 7), incarnation_key(&s, 0, 8), incarnation_key(&t, 0, 7)] {
            assert_ne!(k, other);
        }
        let hex = to_hex(&k);
        assert_eq!(hex.len(), 64);
        assert_eq!(from_hex(&hex), Some(k));
        for bad in ["", "00", &hex[..63], &format!("{}zz", &hex[..62]), &format!("{hex}00")] {
            assert_eq!(from_hex(bad), None, "{bad:?}");
        }
    }

    #[test]
    fn hmac_sha256_matches_rfc_4231_test_case_2() {
        // The code underneath is the standard one: RFC 4231, test case 2.
        let mut mac = HmacSha256::new_from_slice(b"Jefe").unwrap();
        mac.update(b"what do ya want for nothing?");
        let expected = "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843";
        assert_eq!(to_hex(&mac.finalize().into_bytes().into()), expected);
    }
}
