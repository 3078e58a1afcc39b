//! Scenario parameters: every physical parameter, gain, payload, timing and switch of a
//! scenario is a typed, range-checked override (`--set key=value`).

use std::fmt;

use thiserror::Error;

/// A parameter's value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value {
    Real(f64),
    Flag(bool),
    Count(u64),
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::Real(x) => write!(f, "{x}"),
            Value::Flag(b) => write!(f, "{b}"),
            Value::Count(n) => write!(f, "{n}"),
        }
    }
}

impl Value {
    fn kind(&self) -> &'static str {
        match self {
            Value::Real(_) => "a number",
            Value::Flag(_) => "true or false",
            Value::Count(_) => "a whole number",
        }
    }
}

/// Declaration of one parameter.
#[derive(Clone, Debug, PartialEq)]
pub struct Spec {
    pub key: &'static str,
    pub default: Value,
    /// Inclusive physical range (for `Real` and `Count`).
    pub min: f64,
    pub max: f64,
    pub unit: &'static str,
    pub help: &'static str,
}

impl Spec {
    pub fn real(key: &'static str, default: f64, min: f64, max: f64, unit: &'static str, help: &'static str) -> Spec {
        Spec { key, default: Value::Real(default), min, max, unit, help }
    }
    pub fn flag(key: &'static str, default: bool, help: &'static str) -> Spec {
        Spec { key, default: Value::Flag(default), min: 0.0, max: 1.0, unit: "", help }
    }
    pub fn count(key: &'static str, default: u64, min: u64, max: u64, help: &'static str) -> Spec {
        Spec { key, default: Value::Count(default), min: min as f64, max: max as f64, unit: "", help }
    }
}

/// What is wrong with an override.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParamError {
    #[error("unknown parameter `{key}`; valid keys: {}", valid.join(", "))]
    UnknownKey { key: String, valid: Vec<String> },
    #[error("parameter `{key}` must be {expected}, got `{got}`")]
    WrongType { key: String, expected: &'static str, got: String },
    #[error("parameter `{key}` = {value} is outside its range [{min}, {max}] {unit}")]
    OutOfRange { key: String, value: String, min: f64, max: f64, unit: &'static str },
    #[error("override `{text}` is not of the form key=value")]
    Malformed { text: String },
}

/// A scenario's parameters with their current values.
#[derive(Clone, Debug, PartialEq)]
pub struct Params {
    specs: Vec<Spec>,
    values: Vec<Value>,
}

impl Params {
    pub fn new(specs: Vec<Spec>) -> Params {
        let values = specs.iter().map(|s| s.default).collect();
        Params { specs, values }
    }

    pub fn specs(&self) -> &[Spec] {
        &self.specs
    }

    pub fn iter(&self) -> impl Iterator<Item = (&Spec, &Value)> {
        self.specs.iter().zip(self.values.iter())
    }

    fn index(&self, key: &str) -> Result<usize, ParamError> {
        self.specs.iter().position(|s| s.key == key).ok_or_else(|| ParamError::UnknownKey {
            key: key.to_owned(),
            valid: self.specs.iter().map(|s| s.key.to_owned()).collect(),
        })
    }

    /// Apply `key=value`.
    pub fn apply(&mut self, text: &str) -> Result<(), ParamError> {
        let (key, value) = text.split_once('=').ok_or_else(|| ParamError::Malformed { text: text.to_owned() })?;
        self.set(key.trim(), value.trim())
    }

    /// Set `key` from its text form, checking type and range.
    pub fn set(&mut self, key: &str, text: &str) -> Result<(), ParamError> {
        let i = self.index(key)?;
        let spec = &self.specs[i];
        let wrong =
            || ParamError::WrongType { key: key.to_owned(), expected: spec.default.kind(), got: text.to_owned() };
        let out_of_range = || ParamError::OutOfRange {
            key: key.to_owned(),
            value: text.to_owned(),
            min: spec.min,
            max: spec.max,
            unit: spec.unit,
        };
        let value = match spec.default {
            Value::Real(_) => {
                let x: f64 = text.parse().map_err(|_| wrong())?;
                if !x.is_finite() || x < spec.min || x > spec.max {
                    return Err(out_of_range());
                }
                Value::Real(x)
            }
            Value::Flag(_) => Value::Flag(match text {
                "true" | "1" | "on" | "yes" => true,
                "false" | "0" | "off" | "no" => false,
                _ => return Err(wrong()),
            }),
            Value::Count(_) => {
                let n: u64 = text.parse().map_err(|_| wrong())?;
                if (n as f64) < spec.min || (n as f64) > spec.max {
                    return Err(out_of_range());
                }
                Value::Count(n)
            }
        };
        self.values[i] = value;
        Ok(())
    }

    /// Value of a real parameter (0 for a key the scenario does not declare).
    pub fn real(&self, key: &str) -> f64 {
        match self.index(key).map(|i| self.values[i]) {
            Ok(Value::Real(x)) => x,
            Ok(Value::Count(n)) => n as f64,
            Ok(Value::Flag(b)) => f64::from(u8::from(b)),
            Err(_) => 0.0,
        }
    }
    pub fn flag(&self, key: &str) -> bool {
        matches!(self.index(key).map(|i| self.values[i]), Ok(Value::Flag(true)))
    }
    pub fn count(&self, key: &str) -> u64 {
        match self.index(key).map(|i| self.values[i]) {
            Ok(Value::Count(n)) => n,
            Ok(Value::Real(x)) => x as u64,
            _ => 0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> Params {
        Params::new(vec![
            Spec::real("payload_kg", 10.0, 0.0, 30.0, "kg", "payload"),
            Spec::flag("com_compensation", true, "COM-lean on"),
            Spec::count("seed", 0, 0, u64::MAX, "noise seed"),
        ])
    }

    #[test]
    fn overrides_are_typed_and_range_checked() {
        let mut p = params();
        assert_eq!(p.apply("payload_kg=12.5"), Ok(()));
        assert_eq!(p.real("payload_kg"), 12.5);
        assert_eq!(p.apply("com_compensation=false"), Ok(()));
        assert!(!p.flag("com_compensation"));
        assert!(matches!(p.apply("payload_kg=heavy"), Err(ParamError::WrongType { .. })));
        assert!(matches!(p.apply("payload_kg=-1"), Err(ParamError::OutOfRange { .. })));
        assert!(matches!(p.apply("payload_kg=nan"), Err(ParamError::OutOfRange { .. })));
        assert!(matches!(p.apply("com_compensation=maybe"), Err(ParamError::WrongType { .. })));
        assert!(matches!(p.apply("nonsense"), Err(ParamError::Malformed { .. })));
        match p.apply("mass=3") {
            Err(e @ ParamError::UnknownKey { .. }) => {
                let msg = e.to_string();
                assert!(msg.contains("mass") && msg.contains("payload_kg") && msg.contains("com_compensation"));
            }
            other => panic!("{other:?}"),
        }
    }
}
