//! Config validation errors. Every error names the offending field by its
//! dotted path as it is written in the TOML file, e.g. `plant.mass_kg`.

/// A configuration value that was refused at load time. `Display` is the
/// one-line message: ``invalid config: `field` reason``.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid config: `{field}` {reason}")]
pub struct ConfigError {
    /// Dotted path of the field, e.g. `controller.nsmc.phi.q`.
    pub field: String,
    /// What is wrong with it, in words.
    pub reason: String,
}

impl ConfigError {
    /// The refusal of `field` (its dotted path) for `reason`.
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// Prefix the field path with `prefix.` (used when a nested section is validated).
    pub fn within(mut self, prefix: &str) -> Self {
        if !prefix.is_empty() {
            self.field = format!("{prefix}.{}", self.field);
        }
        self
    }
}

/// `v` must be finite.
pub fn finite(field: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ConfigError::new(
            field,
            format!("must be a finite number, got {v}"),
        ))
    }
}

/// `v` must be finite and strictly positive.
pub fn positive(field: &str, v: f64) -> Result<(), ConfigError> {
    finite(field, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(field, format!("must be > 0, got {v}")))
    }
}

/// `v` must be finite and not negative.
pub fn non_negative(field: &str, v: f64) -> Result<(), ConfigError> {
    finite(field, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::new(field, format!("must be >= 0, got {v}")))
    }
}

/// Every element of `v` must be finite.
pub fn all_finite(field: &str, v: &[f64]) -> Result<(), ConfigError> {
    for (i, x) in v.iter().enumerate() {
        finite(&format!("{field}[{i}]"), *x)?;
    }
    Ok(())
}
