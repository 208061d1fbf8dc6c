//! Rollout traces as text: the golden-file format, and a checker that compares a trace
//! against an expected text as it is written, without storing it.
//!
//! Every float is written as its `to_bits()` in 8 hex digits, so a trace is exact: two
//! traces are equal as text exactly when the rollouts were equal bit for bit.
use core::fmt::{self, Write};

/// Writes `values` as `to_bits()` hex, comma-separated.
pub fn write_bits(out: &mut dyn Write, values: &[f32]) -> fmt::Result {
    for (i, v) in values.iter().enumerate() {
        if i > 0 {
            out.write_char(',')?;
        }
        write!(out, "{:08x}", v.to_bits())?;
    }
    Ok(())
}

/// A [`Write`] sink that checks what is written against an expected text.
///
/// The cross-target harnesses render a rollout straight into it, so a device needs no
/// buffer for the trace. Writing never fails; [`Verify::finish`] says whether the whole
/// expected text, and nothing more, was written.
#[derive(Debug, Clone)]
pub struct Verify<'e> {
    expected: &'e [u8],
    pos: usize,
    line: usize,
    mismatch: Option<usize>,
}

impl<'e> Verify<'e> {
    /// A checker for `expected`.
    #[must_use]
    pub const fn new(expected: &'e str) -> Self {
        Verify {
            expected: expected.as_bytes(),
            pos: 0,
            line: 1,
            mismatch: None,
        }
    }

    /// `Ok(())` if exactly the expected text was written, else `Err(line)` with the
    /// 1-based line of the first difference.
    pub fn finish(&self) -> Result<(), usize> {
        match self.mismatch {
            Some(line) => Err(line),
            None if self.pos != self.expected.len() => Err(self.line),
            None => Ok(()),
        }
    }

    /// The expected line `line` (1-based), for a mismatch report.
    #[must_use]
    pub fn expected_line(&self, line: usize) -> &'e str {
        let text = core::str::from_utf8(self.expected).unwrap_or("");
        text.lines()
            .nth(line.saturating_sub(1))
            .unwrap_or("<end of file>")
    }
}

impl Write for Verify<'_> {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        if self.mismatch.is_some() {
            return Ok(());
        }
        for &b in s.as_bytes() {
            if self.expected.get(self.pos) != Some(&b) {
                self.mismatch = Some(self.line);
                return Ok(());
            }
            self.pos += 1;
            if b == b'\n' {
                self.line += 1;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn verify_accepts_exactly_the_expected_text() {
        let mut v = Verify::new("a\nb\n");
        v.write_str("a\n").unwrap();
        v.write_str("b\n").unwrap();
        assert_eq!(v.finish(), Ok(()));
    }

    #[test]
    fn verify_reports_the_first_differing_line() {
        let mut v = Verify::new("a\nb\nc\n");
        v.write_str("a\nx\nc\n").unwrap();
        assert_eq!(v.finish(), Err(2));
        assert_eq!(v.expected_line(2), "b");
    }

    #[test]
    fn verify_rejects_a_prefix_and_an_extension() {
        let mut short = Verify::new("a\nb\n");
        short.write_str("a\n").unwrap();
        assert_eq!(short.finish(), Err(2));
        let mut long = Verify::new("a\n");
        long.write_str("a\nb").unwrap();
        assert_eq!(long.finish(), Err(2));
    }

    #[test]
    fn bits_are_exact_hex() {
        let mut s = String::new();
        write_bits(&mut s, &[1.0, -0.0]).unwrap();
        assert_eq!(s, "3f800000,80000000");
    }
}
