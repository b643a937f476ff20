//! Enums whose variants have one name each, used everywhere the value is written down: in
//! schedules and reports (serde), at the command line (clap's `ValueEnum`, with the `cli`
//! feature), in messages (`Display`) and when parsed back (`FromStr`). [`named_enum!`]
//! generates all of them from the one list of names, so they cannot drift apart.

/// Declares a fieldless enum with one name per variant and derives, from those names,
/// `as_str`, `Display`, `FromStr` (the error lists every name), serde's `Serialize` and
/// `Deserialize` (the names as strings), and clap's `ValueEnum` when `schedules` is built
/// with its `cli` feature.
///
/// ```
/// schedules::named_enum! {
///     /// Which way.
///     "direction", pub enum Direction { Up = "up", Down = "down" }
/// }
/// assert_eq!("down".parse::<Direction>(), Ok(Direction::Down));
/// assert_eq!(Direction::Up.to_string(), "up");
/// assert_eq!(serde_json::to_string(&Direction::Up).unwrap(), "\"up\"");
/// assert!("left".parse::<Direction>().unwrap_err().contains("up, down"));
/// ```
#[macro_export]
macro_rules! named_enum {
    (
        $(#[$meta:meta])*
        $what:literal, $vis:vis enum $name:ident {
            $($(#[$vmeta:meta])* $variant:ident = $text:literal),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        $vis enum $name {
            $($(#[$vmeta])* $variant),+
        }

        impl $name {
            /// Every variant, in declaration order.
            pub const ALL: &'static [$name] = &[$($name::$variant),+];

            /// The variant's name (as in schedules and on the command line).
            pub fn as_str(self) -> &'static str {
                match self {
                    $($name::$variant => $text),+
                }
            }

            /// Every name, comma-separated, for messages.
            pub fn names() -> String {
                [$($text),+].join(", ")
            }
        }

        impl ::std::fmt::Display for $name {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str(self.as_str())
            }
        }

        impl ::std::str::FromStr for $name {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, String> {
                match s {
                    $($text => Ok($name::$variant),)+
                    _ => Err(format!("unknown {} {:?} (expected one of: {})", $what, s, $name::names())),
                }
            }
        }

        impl $crate::names::__serde::Serialize for $name {
            fn serialize<S: $crate::names::__serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.serialize_str(self.as_str())
            }
        }

        impl<'de> $crate::names::__serde::Deserialize<'de> for $name {
            fn deserialize<D: $crate::names::__serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                let text = <::std::string::String as $crate::names::__serde::Deserialize>::deserialize(d)?;
                text.parse().map_err(<D::Error as $crate::names::__serde::de::Error>::custom)
            }
        }

        $crate::__value_enum!($name);
    };
}

#[doc(hidden)]
pub use serde as __serde;

#[cfg(feature = "cli")]
#[doc(hidden)]
pub use clap as __clap;

#[cfg(feature = "cli")]
#[doc(hidden)]
#[macro_export]
macro_rules! __value_enum {
    ($name:ident) => {
        impl $crate::names::__clap::ValueEnum for $name {
            fn value_variants<'a>() -> &'a [Self] {
                $name::ALL
            }
            fn to_possible_value(&self) -> Option<$crate::names::__clap::builder::PossibleValue> {
                Some($crate::names::__clap::builder::PossibleValue::new(self.as_str()))
            }
        }
    };
}

#[cfg(not(feature = "cli"))]
#[doc(hidden)]
#[macro_export]
macro_rules! __value_enum {
    ($name:ident) => {};
}
