//! A sample on the wire between hosts: its fixed `#[repr(C)]` bytes behind
//! its versioned type name and size, so a peer of another build is refused
//! by name, as a local process of another layout is by iceoryx2.

use bytemuck::Pod;

/// Why a received frame was refused.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum FrameError {
    #[error("a frame of {0} bytes is too short to name its type")]
    Truncated(usize),
    #[error(
        "the peer sends {name} ({size} bytes), which this build does not have \
         (it has {known}): a peer of another build"
    )]
    UnknownType {
        name: String,
        size: usize,
        known: String,
    },
    #[error("the peer's {name} is {size} bytes, this build's {expected}: a peer of another build")]
    WrongSize {
        name: String,
        size: usize,
        expected: usize,
    },
}

/// A sample type that crosses hosts.
pub trait Wire: Pod {
    const NAME: &'static str;
}

/// `[name length: u8][name][size: u32 LE][bytes]`.
pub fn encode<T: Wire>(value: &T, into: &mut Vec<u8>) {
    into.clear();
    into.push(T::NAME.len() as u8);
    into.extend_from_slice(T::NAME.as_bytes());
    into.extend_from_slice(&(size_of::<T>() as u32).to_le_bytes());
    into.extend_from_slice(bytemuck::bytes_of(value));
}

/// The type name and payload of a frame, before it is matched to a type.
pub struct Frame<'a> {
    pub name: &'a str,
    pub payload: &'a [u8],
}

pub fn split(bytes: &[u8]) -> Result<Frame<'_>, FrameError> {
    let truncated = || FrameError::Truncated(bytes.len());
    let (&len, rest) = bytes.split_first().ok_or_else(truncated)?;
    let name = rest.get(..len as usize).ok_or_else(truncated)?;
    let rest = &rest[len as usize..];
    let size = rest.get(..4).ok_or_else(truncated)?;
    let size = u32::from_le_bytes(size.try_into().expect("4 bytes")) as usize;
    let payload = &rest[4..];
    let name = std::str::from_utf8(name).map_err(|_| truncated())?;
    if payload.len() != size {
        return Err(truncated());
    }
    Ok(Frame { name, payload })
}

impl Frame<'_> {
    /// The payload as `T`, if the frame names `T`; a size that differs is
    /// a peer of another build.
    pub fn decode<T: Wire>(&self) -> Result<Option<T>, FrameError> {
        if self.name != T::NAME {
            return Ok(None);
        }
        if self.payload.len() != size_of::<T>() {
            return Err(FrameError::WrongSize {
                name: self.name.to_string(),
                size: self.payload.len(),
                expected: size_of::<T>(),
            });
        }
        Ok(Some(bytemuck::pod_read_unaligned(self.payload)))
    }

    /// The refusal for a frame no known type matched.
    pub fn unknown(&self, known: &[&str]) -> FrameError {
        FrameError::UnknownType {
            name: self.name.to_string(),
            size: self.payload.len(),
            known: known.join(", "),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
    #[repr(C)]
    struct Sample {
        seq: u64,
        x: f64,
    }
    impl Wire for Sample {
        const NAME: &'static str = "test.Sample.v1";
    }

    #[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
    #[repr(C)]
    struct Bigger {
        seq: u64,
        x: f64,
        y: f64,
    }
    impl Wire for Bigger {
        const NAME: &'static str = "test.Sample.v1";
    }

    #[test]
    fn a_sample_round_trips_bit_for_bit() {
        let sample = Sample { seq: 7, x: -0.1 };
        let mut bytes = Vec::new();
        encode(&sample, &mut bytes);
        let frame = split(&bytes).unwrap();
        assert_eq!(frame.name, "test.Sample.v1");
        assert_eq!(frame.decode::<Sample>().unwrap(), Some(sample));
    }

    #[test]
    fn the_same_name_with_another_size_is_another_build() {
        let mut bytes = Vec::new();
        encode(
            &Bigger {
                seq: 1,
                x: 0.0,
                y: 0.0,
            },
            &mut bytes,
        );
        let err = split(&bytes).unwrap().decode::<Sample>().unwrap_err();
        assert!(
            err.to_string().contains("24 bytes, this build's 16"),
            "{err}"
        );
    }

    #[test]
    fn cut_or_garbage_frames_are_refused_not_read() {
        let mut bytes = Vec::new();
        encode(&Sample { seq: 1, x: 1.0 }, &mut bytes);
        for cut in 0..bytes.len() {
            assert!(split(&bytes[..cut]).is_err(), "cut at {cut}");
        }
        assert!(split(&[200, 1, 2]).is_err());
    }
}
