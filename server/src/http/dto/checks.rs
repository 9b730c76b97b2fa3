//! Collecting a request's field errors into one 422.

use crate::http::error::{ApiError, FieldError};

/// Collects field errors, then fails with all of them at once.
#[derive(Default)]
pub struct Checks(Vec<FieldError>);

impl Checks {
    /// Records `reason` against `field` unless `ok`.
    pub fn require(&mut self, ok: bool, field: &str, reason: impl Into<String>) -> &mut Self {
        if !ok {
            self.0.push(FieldError {
                field: field.into(),
                reason: reason.into(),
            });
        }
        self
    }

    /// A name: trimmed non-empty, at most `max` characters, no control characters.
    pub fn name(&mut self, field: &str, value: &str, max: usize) -> &mut Self {
        let n = value.chars().count();
        self.require(
            !value.trim().is_empty() && n <= max && !value.chars().any(char::is_control),
            field,
            format!("must be 1 to {max} printable characters, not blank"),
        )
    }

    /// Fails with every recorded error, if any.
    pub fn finish(&mut self) -> Result<(), ApiError> {
        if self.0.is_empty() {
            Ok(())
        } else {
            Err(ApiError::Validation(std::mem::take(&mut self.0)))
        }
    }
}
