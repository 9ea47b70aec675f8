//! Typed filter settings, declared once.
//!
//! [`settings!`](crate::settings) turns one declaration per filter — name, type, default, check
//! and doc comment of each field — into the settings struct, its `Default`, and the [`Settings`]
//! trait (names, kinds, get and set by name, validation), so that the bindings need no
//! per-setting code and a setting cannot be added in one place and forgotten in another.
//! Values cross an API boundary as a [`Value`] of the field's [`Kind`]: a switch is a `bool`,
//! a count an integer, an optional threshold `None` when off.

use crate::error::{Error, Result};

/// The type of a setting.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// A switch.
    Bool,
    /// A whole number (an order, a count of iterations).
    Int,
    /// A real number (a time constant, a threshold, a gain), in the unit of its doc comment.
    Float,
    /// A real number or `None` (off).
    OptFloat,
}

impl Kind {
    /// The name of the kind in messages.
    pub fn describe(self) -> &'static str {
        match self {
            Kind::Bool => "a bool",
            Kind::Int => "an int",
            Kind::Float => "a float",
            Kind::OptFloat => "a float or None",
        }
    }
}

/// A setting's value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value {
    /// A switch.
    Bool(bool),
    /// A whole number.
    Int(i64),
    /// A real number.
    Float(f64),
    /// Off (an optional setting).
    None,
}

/// One declared setting.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Field {
    /// The setting's name (as in Rust, Python and the command line).
    pub name: &'static str,
    /// Its type.
    pub kind: Kind,
    /// Its doc comment (unit and default included).
    pub doc: &'static str,
}

/// Settings of a filter, as declared with [`settings!`](crate::settings).
pub trait Settings: Clone + std::fmt::Debug + PartialEq + Default + Send + Sync {
    /// The declared settings, in declaration order.
    const FIELDS: &'static [Field];
    /// The value of setting `name` (`None` for a name not declared).
    fn get(&self, name: &str) -> Option<Value>;
    /// Sets one setting after checking its type and range (`self` is unchanged on error).
    fn set(&mut self, name: &str, value: Value) -> Result<()>;
    /// Checks every setting (for settings built field by field in Rust).
    fn validate(&self) -> Result<()>;

    /// Default settings with the given overrides.
    fn from_values<'a>(values: impl IntoIterator<Item = (&'a str, Value)>) -> Result<Self> {
        let mut s = Self::default();
        for (k, v) in values {
            s.set(k, v)?;
        }
        Ok(s)
    }

    /// Every setting with its value, in declaration order.
    fn values(&self) -> Vec<(&'static str, Value)> {
        Self::FIELDS.iter().map(|f| (f.name, self.get(f.name).unwrap_or(Value::None))).collect()
    }
}

/// A Rust type a setting can have.
pub trait SettingType: Copy {
    /// Its kind.
    const KIND: Kind;
    /// As a [`Value`].
    fn to_value(self) -> Value;
    /// From a [`Value`] of the right kind (an `Int` is accepted as a `Float`).
    fn from_value(v: Value) -> Option<Self>;
}

impl SettingType for bool {
    const KIND: Kind = Kind::Bool;
    fn to_value(self) -> Value {
        Value::Bool(self)
    }
    fn from_value(v: Value) -> Option<Self> {
        if let Value::Bool(b) = v { Some(b) } else { None }
    }
}

impl SettingType for usize {
    const KIND: Kind = Kind::Int;
    fn to_value(self) -> Value {
        Value::Int(i64::try_from(self).unwrap_or(i64::MAX))
    }
    fn from_value(v: Value) -> Option<Self> {
        if let Value::Int(i) = v { usize::try_from(i).ok() } else { None }
    }
}

fn float(v: Value) -> Option<f64> {
    match v {
        Value::Float(x) => Some(x),
        Value::Int(i) => Some(i as f64),
        _ => None,
    }
}

impl SettingType for f64 {
    const KIND: Kind = Kind::Float;
    fn to_value(self) -> Value {
        Value::Float(self)
    }
    fn from_value(v: Value) -> Option<Self> {
        float(v)
    }
}

impl SettingType for Option<f64> {
    const KIND: Kind = Kind::OptFloat;
    fn to_value(self) -> Value {
        self.map_or(Value::None, Value::Float)
    }
    fn from_value(v: Value) -> Option<Self> {
        if v == Value::None { Some(None) } else { float(v).map(Some) }
    }
}

/// A range check: `Err(what the value must be)`.
pub type Check<T> = fn(&T) -> std::result::Result<(), &'static str>;

/// Any value of the type.
pub fn any<T>(_: &T) -> std::result::Result<(), &'static str> {
    Ok(())
}

/// The largest magnitude of a real setting, and the smallest of a positive one. No time
/// constant, gain, noise level or threshold of these filters is meaningful beyond, and products
/// of settings and readings must not overflow (`beta = 1e300` made NaN quaternions).
pub const SETTING_MAX: f64 = 1e12;
/// See [`SETTING_MAX`].
pub const SETTING_MIN_POSITIVE: f64 = 1e-12;

/// A number in `[1e-12, 1e12]`.
pub fn positive(v: &f64) -> std::result::Result<(), &'static str> {
    if (SETTING_MIN_POSITIVE..=SETTING_MAX).contains(v) {
        Ok(())
    } else {
        Err("a positive number from 1e-12 to 1e12")
    }
}

/// 0 or a number in `[1e-12, 1e12]` (`0` often turns a term off).
pub fn non_negative(v: &f64) -> std::result::Result<(), &'static str> {
    if *v == 0.0 || positive(v).is_ok() { Ok(()) } else { Err("0 or a number from 1e-12 to 1e12") }
}

/// A number in `[1, 1e12]`.
pub fn at_least_one(v: &f64) -> std::result::Result<(), &'static str> {
    if (1.0..=SETTING_MAX).contains(v) { Ok(()) } else { Err("a number from 1 to 1e12") }
}

/// A finite number in `[0, 1]`.
pub fn fraction(v: &f64) -> std::result::Result<(), &'static str> {
    if (0.0..=1.0).contains(v) { Ok(()) } else { Err("a number from 0 to 1") }
}

/// `None` (off) or a finite number > 0.
pub fn off_or_positive(v: &Option<f64>) -> std::result::Result<(), &'static str> {
    match v {
        Some(x) if positive(x).is_err() => Err("None (off) or a positive number from 1e-12 to 1e12"),
        _ => Ok(()),
    }
}

/// `None` (off) or a finite number ≥ 0.
pub fn off_or_non_negative(v: &Option<f64>) -> std::result::Result<(), &'static str> {
    match v {
        Some(x) if non_negative(x).is_err() => Err("None (off), 0 or a number from 1e-12 to 1e12"),
        _ => Ok(()),
    }
}

/// Checks one value, with the message every setting error has.
pub fn check<T: SettingType>(name: &str, v: &T, check: Check<T>) -> Result<()> {
    check(v).map_err(|want| Error::Value {
        arg: "settings",
        msg: format!("`{name}` must be {want}, got {}.", show(v.to_value())),
    })
}

/// The error for a value of the wrong kind.
pub fn wrong_kind(name: &str, kind: Kind, v: Value) -> Error {
    Error::Value { arg: "settings", msg: format!("`{name}` must be {}, got {}.", kind.describe(), show(v)) }
}

/// The error for a name that is not declared.
pub fn unknown(name: &str, fields: &[Field]) -> Error {
    let names: Vec<&str> = fields.iter().map(|f| f.name).collect();
    let msg = if names.is_empty() {
        format!("unknown setting `{name}`: this filter has no settings.")
    } else {
        format!("unknown setting `{name}`; expected one of {}.", names.join(", "))
    };
    Error::Value { arg: "settings", msg }
}

fn show(v: Value) -> String {
    match v {
        Value::Bool(b) => if b { "True" } else { "False" }.into(),
        Value::Int(i) => i.to_string(),
        Value::Float(x) => format!("{x:?}"),
        Value::None => "None".into(),
    }
}

/// Declares a settings struct: each field's doc comment, name, type, default and range check
/// (a [`Check`] such as [`positive`]); see the module docs.
#[macro_export]
macro_rules! settings {
    (
        $(#[doc = $sdoc:expr])*
        $name:ident {
            $(
                $(#[doc = $doc:expr])*
                $field:ident : $ty:ty = $default:expr, $check:expr;
            )*
        }
    ) => {
        $(#[doc = $sdoc])*
        #[derive(Clone, Debug, PartialEq)]
        pub struct $name {
            $( $(#[doc = $doc])* pub $field: $ty, )*
        }

        impl Default for $name {
            fn default() -> Self {
                $name { $( $field: $default, )* }
            }
        }

        impl $crate::filters::settings::Settings for $name {
            const FIELDS: &'static [$crate::filters::settings::Field] = &[
                $( $crate::filters::settings::Field {
                    name: stringify!($field),
                    kind: <$ty as $crate::filters::settings::SettingType>::KIND,
                    doc: concat!($($doc, "\n",)*),
                }, )*
            ];

            #[allow(unused_imports)]
            fn get(&self, name: &str) -> Option<$crate::filters::settings::Value> {
                use $crate::filters::settings::SettingType;
                match name {
                    $( stringify!($field) => Some(self.$field.to_value()), )*
                    _ => None,
                }
            }

            #[allow(unused_imports, unused_variables)]
            fn set(&mut self, name: &str, value: $crate::filters::settings::Value) -> $crate::Result<()> {
                use $crate::filters::settings::{SettingType, check, unknown, wrong_kind};
                match name {
                    $( stringify!($field) => {
                        let v = <$ty>::from_value(value)
                            .ok_or_else(|| wrong_kind(name, <$ty>::KIND, value))?;
                        check::<$ty>(name, &v, $check)?;
                        self.$field = v;
                        Ok(())
                    } )*
                    _ => Err(unknown(name, Self::FIELDS)),
                }
            }

            fn validate(&self) -> $crate::Result<()> {
                $( $crate::filters::settings::check::<$ty>(stringify!($field), &self.$field, $check)?; )*
                Ok(())
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    crate::settings! {
        /// Test settings.
        Demo {
            /// A time constant (s), default 2.
            tau: f64 = 2.0, positive;
            /// A switch, default on.
            on: bool = true, any;
            /// An order, default 1.
            order: usize = 1, |v: &usize| if (1..=3).contains(v) { Ok(()) } else { Err("1, 2 or 3") };
            /// A gate (m/s²), default off.
            gate: Option<f64> = None, off_or_positive;
        }
    }

    #[test]
    fn declared_once_typed_and_checked() {
        let names: Vec<_> = Demo::FIELDS.iter().map(|f| (f.name, f.kind)).collect();
        assert_eq!(
            names,
            [("tau", Kind::Float), ("on", Kind::Bool), ("order", Kind::Int), ("gate", Kind::OptFloat)]
        );
        assert!(Demo::FIELDS[0].doc.contains("default 2"));
        let mut d = Demo::default();
        d.set("tau", Value::Int(3)).unwrap();
        d.set("on", Value::Bool(false)).unwrap();
        d.set("gate", Value::Float(1.5)).unwrap();
        assert_eq!(d, Demo { tau: 3.0, on: false, order: 1, gate: Some(1.5) });
        assert_eq!(d.get("gate"), Some(Value::Float(1.5)));
        // A bool is not a number and a number is not a bool; ranges are checked; `d` unchanged.
        for (k, v, msg) in [
            ("on", Value::Float(1.0), "`on` must be a bool, got 1.0."),
            ("tau", Value::Bool(true), "`tau` must be a float, got True."),
            ("tau", Value::Float(-1.0), "`tau` must be a positive number from 1e-12 to 1e12, got -1.0."),
            (
                "tau",
                Value::Float(f64::INFINITY),
                "`tau` must be a positive number from 1e-12 to 1e12, got inf.",
            ),
            ("tau", Value::Float(1e300), "`tau` must be a positive number from 1e-12 to 1e12, got 1e300."),
            ("order", Value::Int(4), "`order` must be 1, 2 or 3, got 4."),
            ("order", Value::Int(-1), "`order` must be an int, got -1."),
            (
                "gate",
                Value::Float(0.0),
                "`gate` must be None (off) or a positive number from 1e-12 to 1e12, got 0.0.",
            ),
        ] {
            let e = d.clone().set(k, v).unwrap_err();
            assert_eq!(e.to_string(), format!("Invalid `settings`: {msg}"));
        }
        assert!(
            d.clone().set("nope", Value::Int(1)).unwrap_err().to_string().contains("tau, on, order, gate")
        );
        assert!(Demo { tau: -1.0, ..Demo::default() }.validate().is_err());
        assert_eq!(Demo::from_values([("order", Value::Int(2))]).unwrap().order, 2);
    }
}
