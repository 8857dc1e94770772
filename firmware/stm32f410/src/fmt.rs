//! Logging that compiles away: with the `defmt` feature these are defmt's macros (over RTT); without it they only
//! borrow their arguments, so release builds carry no strings and no formatting code.
//!
//! Declared first in `main.rs` with `#[macro_use]`, so every module sees the macros by their plain names.
#![allow(unused_macros)]

#[cfg(feature = "defmt")]
macro_rules! info {
    ($($arg:tt)*) => { ::defmt::info!($($arg)*) };
}
#[cfg(not(feature = "defmt"))]
macro_rules! info {
    ($s:literal $(, $x:expr)* $(,)?) => {{ $( let _ = &$x; )* }};
}

#[cfg(feature = "defmt")]
macro_rules! warn {
    ($($arg:tt)*) => { ::defmt::warn!($($arg)*) };
}
#[cfg(not(feature = "defmt"))]
macro_rules! warn {
    ($s:literal $(, $x:expr)* $(,)?) => {{ $( let _ = &$x; )* }};
}

/// A value's `Debug` form as a defmt argument.
#[cfg(feature = "defmt")]
macro_rules! dbg_fmt {
    ($e:expr) => {
        ::defmt::Debug2Format(&$e)
    };
}
#[cfg(not(feature = "defmt"))]
macro_rules! dbg_fmt {
    ($e:expr) => {
        &$e
    };
}
