//! Inflating zip entries from outside (frame zips, bundle archives) as a stream, with their
//! size and compression ratio checked as they grow, so that a zip bomb stops within a few MB
//! of output instead of filling memory or disk (issue 19, defect 6).
//!
//! An entry is read through [`Bounded`], which counts the bytes it inflates and fails as soon
//! as they pass the caller's cap for one entry, the archive's remaining [`Budget`], or
//! [`MAX_RATIO`] times the entry's compressed size (past [`RATIO_GRACE_BYTES`]). The entry's
//! declared size is never trusted: it is read from the archive, which the sender wrote.

use std::io::{self, Read};

/// Most bytes an entry may inflate to per compressed byte, once past [`RATIO_GRACE_BYTES`].
/// Images barely deflate (PNG and JPEG are compressed already, ~1:1); an uncompressed TIFF of a
/// dark frame reaches tens to one. Deflate itself cannot pass ~1032:1, so this catches a bomb
/// long before a size cap would, while every image format's ratio stays far below it.
pub const MAX_RATIO: u64 = 200;

/// Output allowed before the ratio is checked: tiny files (a manifest, a small CSV) may deflate
/// far better than images, and are harmless at this size.
pub const RATIO_GRACE_BYTES: u64 = 4 << 20;

/// Why an entry stopped inflating.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refused {
    /// The entry inflated past its own cap (bytes).
    #[error("{name} unpacks to more than {max} bytes")]
    EntryTooLarge { name: String, max: u64 },
    /// The archive as a whole inflated past its budget (bytes).
    #[error("the archive unpacks to more than {max} bytes")]
    ArchiveTooLarge { max: u64 },
    /// The entry inflated past [`MAX_RATIO`] times its compressed size: a zip bomb.
    #[error("{name} unpacks to more than {MAX_RATIO} times its compressed size (a zip bomb?)")]
    Ratio { name: String },
}

impl Refused {
    /// The refusal inside an I/O error made by [`Bounded`], if it is one.
    pub fn of(e: &io::Error) -> Option<&Refused> {
        e.get_ref()
            .and_then(|inner| inner.downcast_ref::<Refused>())
    }
}

/// What a whole archive may still inflate to, shared by its entries (bytes).
#[derive(Debug, Clone, Copy)]
pub struct Budget {
    /// The budget the archive started with.
    pub max: u64,
    /// What is left of it.
    pub left: u64,
}

impl Budget {
    /// A budget of `max` bytes for one archive.
    pub fn new(max: u64) -> Budget {
        Budget { max, left: max }
    }
}

/// A reader of one zip entry that fails (with an I/O error holding [`Refused`]) once its
/// output passes a bound; see the module docs.
pub struct Bounded<'b, R> {
    inner: R,
    name: String,
    read: u64,
    max: u64,
    compressed: u64,
    budget: &'b mut Budget,
}

impl<'b, R: Read> Bounded<'b, R> {
    /// Wraps `inner`, the entry `name` of `compressed` bytes in the archive, allowed at most
    /// `max` bytes of output and what is left of `budget`.
    pub fn new(inner: R, name: &str, compressed: u64, max: u64, budget: &'b mut Budget) -> Self {
        Bounded {
            inner,
            name: name.to_string(),
            read: 0,
            max,
            compressed,
            budget,
        }
    }
}

impl<R: Read> Read for Bounded<'_, R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.read += n as u64;
        let refused = if self.read > self.max {
            Some(Refused::EntryTooLarge {
                name: self.name.clone(),
                max: self.max,
            })
        } else if n as u64 > self.budget.left {
            Some(Refused::ArchiveTooLarge {
                max: self.budget.max,
            })
        } else if self.read > RATIO_GRACE_BYTES
            && self.read > self.compressed.saturating_mul(MAX_RATIO)
        {
            Some(Refused::Ratio {
                name: self.name.clone(),
            })
        } else {
            None
        };
        if let Some(r) = refused {
            return Err(io::Error::new(io::ErrorKind::InvalidData, r));
        }
        self.budget.left -= n as u64;
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn drain(data: &[u8], compressed: u64, max: u64, budget: &mut Budget) -> io::Result<u64> {
        let mut r = Bounded::new(data, "e", compressed, max, budget);
        io::copy(&mut r, &mut io::sink())
    }

    #[test]
    fn stops_at_the_entry_cap() {
        let mut b = Budget::new(u64::MAX);
        let e = drain(&[0; 10_000], 10_000, 4096, &mut b).unwrap_err();
        assert!(matches!(
            Refused::of(&e),
            Some(Refused::EntryTooLarge { .. })
        ));
    }

    #[test]
    fn stops_a_bomb_by_its_ratio_past_the_grace() {
        let mut b = Budget::new(u64::MAX);
        let data = vec![0; (RATIO_GRACE_BYTES + 1) as usize];
        let e = drain(&data, 1000, u64::MAX, &mut b).unwrap_err();
        assert!(matches!(Refused::of(&e), Some(Refused::Ratio { .. })));
        let mut b = Budget::new(u64::MAX);
        assert_eq!(
            drain(&data, data.len() as u64, u64::MAX, &mut b).unwrap(),
            data.len() as u64
        );
    }

    #[test]
    fn the_budget_is_shared_by_the_entries() {
        let mut b = Budget::new(15_000);
        assert_eq!(
            drain(&[1; 10_000], 10_000, u64::MAX, &mut b).unwrap(),
            10_000
        );
        let e = drain(&[1; 10_000], 10_000, u64::MAX, &mut b).unwrap_err();
        assert!(matches!(
            Refused::of(&e),
            Some(Refused::ArchiveTooLarge { max: 15_000 })
        ));
    }
}
