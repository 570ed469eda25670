//! `device_schema!`: how the one parameter table in [`super::schema`] becomes the schema tables,
//! the typed device and the conversion between them.
//!
//! Each line of the table names a device field, its Rust type and what it is in the file:
//!
//! ```text
//! field: f64 = param("group.sub.name", "SI unit", RANGE, "description"),   // a physical parameter
//! field: bool = switch("group.name", "description"),                       // a boolean or enum switch
//! field: Type = group { items },             // a sub-struct, declared here
//! field: Type = shared { items },            // another instance of a sub-struct declared by a `group`
//! field: Type = closed_bomb_group { items }, // Option<Type>, present only for `test.kind` closed_bomb
//! field: Type = effect_group { items },      // Option<Type>, present when `effects.<field>` is in the file
//! field: String = metadata("name"),          // the document's `name`
//! ```
//!
//! From it the macro generates, in table order: the struct of every `group` (each parameter's
//! field documented with its description, path and unit), `SCHEMA` and `OPTIONS`, the reading of
//! a validated document into the device (`Device::from_document`) and the reverse listing of the
//! device's values by path (`Device::parameter_values`). A `shared` instance must list the same
//! fields as its `group`, which the compiler checks through the struct literal it builds.
//! Parameters of a `closed_bomb_group` get `When::ClosedBomb`, those of an `effect_group`
//! `When::Effect("<field>")` (the field's name is the effect's name in the file), all others
//! `When::Always`.

use super::document::{DeviceConfig, OptionValue};
use super::error::ConfigError;
use super::schema::OptionKind;

/// The Rust type a parameter's SI value is stored as in the device.
pub(crate) trait ParamType: Copy {
    fn from_si(si: f64) -> Self;
    fn to_si(self) -> f64;
}

impl ParamType for f64 {
    fn from_si(si: f64) -> f64 {
        si
    }

    fn to_si(self) -> f64 {
        self
    }
}

/// Counts.
impl ParamType for u32 {
    fn from_si(si: f64) -> u32 {
        // Counts are validated as small whole numbers by their ranges.
        si as u32
    }

    fn to_si(self) -> f64 {
        f64::from(self)
    }
}

/// The Rust type of a switch: a boolean, or an enum of the choices listed in `KIND`.
pub(crate) trait Switch: Sized {
    const KIND: OptionKind;
    fn from_option(value: &OptionValue) -> Option<Self>;
}

impl Switch for bool {
    const KIND: OptionKind = OptionKind::Bool;

    fn from_option(value: &OptionValue) -> Option<bool> {
        match value {
            OptionValue::Bool(b) => Some(*b),
            OptionValue::Choice(_) => None,
        }
    }
}

/// A switch of a validated document as its Rust type.
pub(crate) fn read_switch<T: Switch>(doc: &DeviceConfig, path: &str) -> Result<T, ConfigError> {
    let value = doc.get_option(path)?;
    // The document was checked against `T::KIND`, so a mismatch is a table defect; it is still
    // reported as the value's type rather than a panic.
    T::from_option(&value).ok_or_else(|| {
        let (expected, found) = match (T::KIND, &value) {
            (OptionKind::Bool, _) => ("a boolean", "a string"),
            (OptionKind::Choice(_), OptionValue::Bool(_)) => ("a string", "a boolean"),
            (OptionKind::Choice(_), OptionValue::Choice(_)) => ("one of the listed choices", "another string"),
        };
        ConfigError::WrongType { file: doc.source_name().to_string(), path: path.to_string(), expected, found }
    })
}

/// Generates the device structs, `SCHEMA`, `OPTIONS` and the conversions from the table; see
/// the module documentation for the grammar.
macro_rules! device_schema {
    // ---- entry: the device struct, then everything generated from its items ------------------
    (
        $(#[$attr:meta])*
        pub struct $device:ident {
            $( $(#[$field_attr:meta])* $field:ident : $ty:ident = $kind:ident $args:tt , )*
        }
    ) => {
        $(#[$attr])*
        pub struct $device {
            $(
                $(#[$field_attr])*
                #[doc = $crate::config::macros::device_schema!(@doc $kind $ty $args)]
                pub $field: $crate::config::macros::device_schema!(@type $kind $ty),
            )*
        }
        $( $crate::config::macros::device_schema!(@declare $kind $ty $args); )*
        $crate::config::macros::device_schema!(@tables [] [] $( $field : $ty = $kind $args , )*);

        impl $device {
            /// Reads a validated document into the device, field by field in table order.
            pub(super) fn from_document(
                doc: &$crate::config::DeviceConfig,
            ) -> Result<$device, $crate::config::ConfigError> {
                Ok($crate::config::macros::device_schema!(@read doc, $device, group { $( $field : $ty = $kind $args , )* }))
            }

            /// Every parameter the device holds, as (dotted path, value in its SI unit), in
            /// [`SCHEMA`] order; counts as numbers. A document holding these values reads back
            /// into this device.
            pub fn parameter_values(&self) -> Vec<(&'static str, f64)> {
                let device = self;
                let mut values = Vec::with_capacity(SCHEMA.len());
                $crate::config::macros::device_schema!(@values values, device, group { $( $field : $ty = $kind $args , )* });
                values
            }
        }
    };

    // ---- field types and docs -------------------------------------------------------------------
    (@type closed_bomb_group $ty:ident) => { Option<$ty> };
    (@type effect_group $ty:ident) => { Option<$ty> };
    (@type $kind:ident $ty:ident) => { $ty };

    (@doc param $ty:ident ($path:literal, $unit:literal, $range:expr, $desc:literal)) => {
        concat!($desc, ".\n\nParameter `", $path, "`, SI unit `", $unit, "`.")
    };
    (@doc switch $ty:ident ($path:literal, $desc:literal)) => { concat!($desc, ".\n\nSwitch `", $path, "`.") };
    (@doc metadata $ty:ident ("name")) => { "The document's `name`." };
    (@doc $kind:ident $ty:ident $args:tt) => { concat!("See [`", stringify!($ty), "`].") };

    // ---- struct declarations ------------------------------------------------------------------
    (@declare group $ty:ident {
        $(#![$attr:meta])*
        $( $(#[$field_attr:meta])* $field:ident : $fty:ident = $kind:ident $args:tt , )*
    }) => {
        $(#[$attr])*
        #[derive(Debug, Clone, Copy, PartialEq)]
        pub struct $ty {
            $(
                $(#[$field_attr])*
                #[doc = $crate::config::macros::device_schema!(@doc $kind $fty $args)]
                pub $field: $crate::config::macros::device_schema!(@type $kind $fty),
            )*
        }
        $( $crate::config::macros::device_schema!(@declare $kind $fty $args); )*
    };
    (@declare closed_bomb_group $ty:ident $body:tt) => {
        $crate::config::macros::device_schema!(@declare group $ty $body);
    };
    (@declare effect_group $ty:ident $body:tt) => {
        $crate::config::macros::device_schema!(@declare group $ty $body);
    };
    (@declare $kind:ident $ty:ident $args:tt) => {};

    // ---- SCHEMA and OPTIONS: the items flattened in table order --------------------------------
    (@tables [$($params:tt)*] [$($switches:tt)*]) => {
        /// Every physical parameter of the format, in file order.
        pub static SCHEMA: &[$crate::config::schema::ParamSpec] = &[$($params)*];
        /// Every switch of the format, in file order.
        pub static OPTIONS: &[$crate::config::schema::OptionSpec] = &[$($switches)*];
    };
    (@tables [$($params:tt)*] [$($switches:tt)*]
        $(#[$field_attr:meta])* $field:ident : $ty:ident = param $args:tt , $($rest:tt)*
    ) => {
        $crate::config::macros::device_schema!(@tables
            [$($params)* $crate::config::macros::device_schema!(@spec group $args),]
            [$($switches)*]
            $($rest)*
        );
    };
    (@tables [$($params:tt)*] [$($switches:tt)*]
        $(#[$field_attr:meta])* $field:ident : $ty:ident = switch ($path:literal, $desc:literal) , $($rest:tt)*
    ) => {
        $crate::config::macros::device_schema!(@tables
            [$($params)*]
            [$($switches)* $crate::config::schema::OptionSpec {
                path: $path,
                kind: <$ty as $crate::config::macros::Switch>::KIND,
                description: $desc,
            },]
            $($rest)*
        );
    };
    (@tables [$($params:tt)*] [$($switches:tt)*]
        $(#[$field_attr:meta])* $field:ident : $ty:ident = metadata $args:tt , $($rest:tt)*
    ) => {
        $crate::config::macros::device_schema!(@tables [$($params)*] [$($switches)*] $($rest)*);
    };
    // An effect: its parameters carry the effect's name, the field's.
    (@tables [$($params:tt)*] [$($switches:tt)*]
        $(#[$field_attr:meta])* $field:ident : $ty:ident = effect_group {
            $(#![$attr:meta])*
            $( $(#[$pattr:meta])* $pfield:ident : $pty:ident = param $pargs:tt , )*
        } , $($rest:tt)*
    ) => {
        $crate::config::macros::device_schema!(@tables
            [$($params)* $( $crate::config::macros::device_schema!(@effect_spec $field $pargs), )*]
            [$($switches)*]
            $($rest)*
        );
    };
    // A group of parameters only (of any kind): all its entries in one step.
    (@tables [$($params:tt)*] [$($switches:tt)*]
        $(#[$field_attr:meta])* $field:ident : $ty:ident = $kind:ident {
            $(#![$attr:meta])*
            $( $(#[$pattr:meta])* $pfield:ident : $pty:ident = param $pargs:tt , )*
        } , $($rest:tt)*
    ) => {
        $crate::config::macros::device_schema!(@tables
            [$($params)* $( $crate::config::macros::device_schema!(@spec $kind $pargs), )*]
            [$($switches)*]
            $($rest)*
        );
    };
    // A group holding groups or switches: its items take its place.
    (@tables [$($params:tt)*] [$($switches:tt)*]
        $(#[$field_attr:meta])* $field:ident : $ty:ident = group {
            $(#![$attr:meta])*
            $( $(#[$iattr:meta])* $ifield:ident : $ity:ident = $ikind:ident $iargs:tt , )*
        } , $($rest:tt)*
    ) => {
        $crate::config::macros::device_schema!(@tables
            [$($params)*]
            [$($switches)*]
            $( $ifield : $ity = $ikind $iargs , )*
            $($rest)*
        );
    };

    (@spec closed_bomb_group ($path:literal, $unit:literal, $range:expr, $desc:literal)) => {
        $crate::config::schema::ParamSpec {
            path: $path,
            unit: $unit,
            range: $range,
            when: $crate::config::schema::When::ClosedBomb,
            description: $desc,
        }
    };
    (@effect_spec $name:ident ($path:literal, $unit:literal, $range:expr, $desc:literal)) => {
        $crate::config::schema::ParamSpec {
            path: $path,
            unit: $unit,
            range: $range,
            when: $crate::config::schema::When::Effect(stringify!($name)),
            description: $desc,
        }
    };
    (@spec $kind:ident ($path:literal, $unit:literal, $range:expr, $desc:literal)) => {
        $crate::config::schema::ParamSpec {
            path: $path,
            unit: $unit,
            range: $range,
            when: $crate::config::schema::When::Always,
            description: $desc,
        }
    };

    // ---- document -> device -----------------------------------------------------------------
    (@read $doc:ident, $ty:ident, group {
        $(#![$attr:meta])*
        $( $(#[$field_attr:meta])* $field:ident : $fty:ident = $kind:ident $args:tt , )*
    }) => {
        $ty { $( $field: $crate::config::macros::device_schema!(@read_field $doc, $field, $fty, $kind $args), )* }
    };
    (@read_field $doc:ident, $field:ident, $ty:ident, effect_group $body:tt) => {
        if $doc.effect_present(stringify!($field)) {
            Some($crate::config::macros::device_schema!(@read $doc, $ty, group $body))
        } else {
            None
        }
    };
    (@read_field $doc:ident, $field:ident, $ty:ident, $kind:ident $args:tt) => {
        $crate::config::macros::device_schema!(@read $doc, $ty, $kind $args)
    };
    (@read $doc:ident, $ty:ident, shared $body:tt) => {
        $crate::config::macros::device_schema!(@read $doc, $ty, group $body)
    };
    (@read $doc:ident, $ty:ident, closed_bomb_group $body:tt) => {
        if $crate::config::schema::When::ClosedBomb.applies($doc.test_kind()) {
            Some($crate::config::macros::device_schema!(@read $doc, $ty, group $body))
        } else {
            None
        }
    };
    (@read $doc:ident, $ty:ident, param ($path:literal, $($rest:tt)*)) => {
        <$ty as $crate::config::macros::ParamType>::from_si($doc.get($path)?)
    };
    (@read $doc:ident, $ty:ident, switch ($path:literal, $desc:literal)) => {
        $crate::config::macros::read_switch::<$ty>($doc, $path)?
    };
    (@read $doc:ident, $ty:ident, metadata ("name")) => {
        $doc.name().to_string()
    };

    // ---- device -> values by path -------------------------------------------------------------
    (@values $out:ident, $value:expr, group {
        $(#![$attr:meta])*
        $( $(#[$field_attr:meta])* $field:ident : $fty:ident = $kind:ident $args:tt , )*
    }) => {
        $( $crate::config::macros::device_schema!(@values $out, $value.$field, $kind $args); )*
    };
    (@values $out:ident, $value:expr, shared $body:tt) => {
        $crate::config::macros::device_schema!(@values $out, $value, group $body);
    };
    (@values $out:ident, $value:expr, closed_bomb_group $body:tt) => {
        if let Some(present) = &$value {
            $crate::config::macros::device_schema!(@values $out, present, group $body);
        }
    };
    (@values $out:ident, $value:expr, effect_group $body:tt) => {
        if let Some(present) = &$value {
            $crate::config::macros::device_schema!(@values $out, present, group $body);
        }
    };
    (@values $out:ident, $value:expr, param ($path:literal, $($rest:tt)*)) => {
        $out.push(($path, $crate::config::macros::ParamType::to_si($value)));
    };
    (@values $out:ident, $value:expr, $kind:ident $args:tt) => {};
}

pub(crate) use device_schema;
