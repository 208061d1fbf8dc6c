//! An exact byte form for the values MPI ranks exchange (an iteration's samples): integers
//! little-endian, every float as its bits, so what a rank receives is bit for bit what
//! another computed. Nothing here knows an environment or an algorithm; the sample and
//! input types implement [`Wire`] where they are defined ([`wire_struct!`] lists the
//! fields of a plain struct).
use std::fmt;

/// A byte form that decodes to exactly the value encoded.
pub trait Wire: Sized {
    /// Appends the value's bytes.
    fn put(&self, out: &mut Vec<u8>);
    /// Reads a value from the front of `inp` and advances it.
    fn take(inp: &mut &[u8]) -> Result<Self, WireError>;
}

/// Bytes that do not decode: too few, or a tag no value has.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WireError(pub &'static str);

impl fmt::Display for WireError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "a message between ranks does not decode: {}", self.0)
    }
}

impl std::error::Error for WireError {}

fn front<const N: usize>(inp: &mut &[u8]) -> Result<[u8; N], WireError> {
    let (head, rest) = inp
        .split_first_chunk::<N>()
        .ok_or(WireError("it ends early"))?;
    *inp = rest;
    Ok(*head)
}

macro_rules! wire_int {
    ($($t:ty),*) => {$(
        impl Wire for $t {
            fn put(&self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
            fn take(inp: &mut &[u8]) -> Result<Self, WireError> {
                Ok(<$t>::from_le_bytes(front(inp)?))
            }
        }
    )*};
}
wire_int!(u8, u16, u32, u64, i64, f32, f64);

impl Wire for usize {
    fn put(&self, out: &mut Vec<u8>) {
        (*self as u64).put(out);
    }
    fn take(inp: &mut &[u8]) -> Result<Self, WireError> {
        usize::try_from(u64::take(inp)?).map_err(|_| WireError("a length too large"))
    }
}

impl Wire for bool {
    fn put(&self, out: &mut Vec<u8>) {
        out.push(u8::from(*self));
    }
    fn take(inp: &mut &[u8]) -> Result<Self, WireError> {
        match u8::take(inp)? {
            0 => Ok(false),
            1 => Ok(true),
            _ => Err(WireError("a bool that is not 0 or 1")),
        }
    }
}

impl<T: Wire + Copy + Default, const N: usize> Wire for [T; N] {
    fn put(&self, out: &mut Vec<u8>) {
        for v in self {
            v.put(out);
        }
    }
    fn take(inp: &mut &[u8]) -> Result<Self, WireError> {
        // In place: an iteration's samples hold millions of these.
        let mut out = [T::default(); N];
        for v in &mut out {
            *v = T::take(inp)?;
        }
        Ok(out)
    }
}

impl<T: Wire> Wire for Option<T> {
    fn put(&self, out: &mut Vec<u8>) {
        match self {
            None => out.push(0),
            Some(v) => {
                out.push(1);
                v.put(out);
            }
        }
    }
    fn take(inp: &mut &[u8]) -> Result<Self, WireError> {
        match u8::take(inp)? {
            0 => Ok(None),
            1 => Ok(Some(T::take(inp)?)),
            _ => Err(WireError("an option tag that is not 0 or 1")),
        }
    }
}

impl<T: Wire> Wire for Vec<T> {
    fn put(&self, out: &mut Vec<u8>) {
        self.len().put(out);
        for v in self {
            v.put(out);
        }
    }
    fn take(inp: &mut &[u8]) -> Result<Self, WireError> {
        let n = usize::take(inp)?;
        // Each element takes at least one byte: a length past the message is corrupt.
        if n > inp.len() {
            return Err(WireError("a length past the end"));
        }
        // A corrupt length cannot ask for much more memory than the message's own size.
        let mut out = Vec::with_capacity(n.min(inp.len() / std::mem::size_of::<T>().max(1)));
        for _ in 0..n {
            out.push(T::take(inp)?);
        }
        Ok(out)
    }
}

impl Wire for String {
    fn put(&self, out: &mut Vec<u8>) {
        self.as_bytes().to_vec().put(out);
    }
    fn take(inp: &mut &[u8]) -> Result<Self, WireError> {
        String::from_utf8(Vec::<u8>::take(inp)?).map_err(|_| WireError("text that is not UTF-8"))
    }
}

/// `impl Wire` for a struct by its fields, in the order listed (all of them).
#[macro_export]
macro_rules! wire_struct {
    ($t:ident < $($g:ident),+ > { $($f:ident),* $(,)? }) => {
        impl<$($g: $crate::engine::wire::Wire),+> $crate::engine::wire::Wire for $t<$($g),+> {
            fn put(&self, out: &mut Vec<u8>) {
                $( $crate::engine::wire::Wire::put(&self.$f, out); )*
            }
            fn take(inp: &mut &[u8]) -> Result<Self, $crate::engine::wire::WireError> {
                Ok(Self { $( $f: $crate::engine::wire::Wire::take(inp)?, )* })
            }
        }
    };
    ($t:ty { $($f:ident),* $(,)? }) => {
        impl $crate::engine::wire::Wire for $t {
            fn put(&self, out: &mut Vec<u8>) {
                $( $crate::engine::wire::Wire::put(&self.$f, out); )*
            }
            fn take(inp: &mut &[u8]) -> Result<Self, $crate::engine::wire::WireError> {
                Ok(Self { $( $f: $crate::engine::wire::Wire::take(inp)?, )* })
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round<T: Wire + PartialEq + fmt::Debug>(v: T) {
        let mut b = Vec::new();
        v.put(&mut b);
        let mut inp = &b[..];
        assert_eq!(T::take(&mut inp).unwrap(), v);
        assert!(inp.is_empty());
        // Every strict prefix is an error, not a panic.
        for cut in 0..b.len() {
            assert!(T::take(&mut &b[..cut]).is_err(), "prefix {cut}");
        }
    }

    #[test]
    fn values_come_back_bit_for_bit() {
        round(-0.0f32);
        round(f32::from_bits(0x7fc0_0001).to_bits());
        round([1.5f32, -2.25, f32::MIN_POSITIVE]);
        round(Some(3u16));
        round(None::<u64>);
        round(vec![true, false]);
        round(String::from("rank 1: ä"));
        assert!(bool::take(&mut &[2u8][..]).is_err());
        assert!(Vec::<u8>::take(&mut &[9u8, 0, 0, 0, 0, 0, 0, 0, 1][..]).is_err());
    }
}
