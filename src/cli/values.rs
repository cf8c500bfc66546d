//! Value parsers of the number flags: every f64 flag parses through [`Number`] (or [`Point`]),
//! which refuses NaN, infinities and values outside the flag's range with a message that
//! names the flag and its value ("--seconds -1: give a positive duration (s)"); clap exits 2.
//!
//! The flags that take numbers also set `allow_hyphen_values`, so that `--seconds -1` and
//! `--phase-deg -inf` reach the check instead of being taken for flags.

use std::ffi::OsStr;

use clap::builder::TypedValueParser;
use clap::error::ErrorKind;

/// One end of a range.
#[derive(Debug, Clone, Copy)]
enum End {
    Open,
    Incl(f64),
    Excl(f64),
}

/// A finite number within a range; `hint` says what to give ("give a positive duration (s)").
#[derive(Debug, Clone, Copy)]
pub struct Number {
    lo: End,
    hi: End,
    hint: &'static str,
}

/// A finite number > 0.
pub const fn positive(hint: &'static str) -> Number {
    Number {
        lo: End::Excl(0.0),
        hi: End::Open,
        hint,
    }
}

/// A finite number >= 0.
pub const fn non_negative(hint: &'static str) -> Number {
    Number {
        lo: End::Incl(0.0),
        hi: End::Open,
        hint,
    }
}

/// A number in the closed range lo..=hi.
pub const fn within(lo: f64, hi: f64, hint: &'static str) -> Number {
    Number {
        lo: End::Incl(lo),
        hi: End::Incl(hi),
        hint,
    }
}

/// A number in the open range (lo, hi).
pub const fn inside(lo: f64, hi: f64, hint: &'static str) -> Number {
    Number {
        lo: End::Excl(lo),
        hi: End::Excl(hi),
        hint,
    }
}

/// A number in (lo, hi]: above lo, at most hi.
pub const fn above_up_to(lo: f64, hi: f64, hint: &'static str) -> Number {
    Number {
        lo: End::Excl(lo),
        hi: End::Incl(hi),
        hint,
    }
}

impl Number {
    /// `Ok(v)` for an accepted value, else the message after "--flag VALUE: ".
    pub fn check(&self, text: &str) -> Result<f64, String> {
        let v: f64 = text
            .trim()
            .parse()
            .map_err(|_| format!("not a number; {}", self.hint))?;
        if !v.is_finite() {
            return Err(format!("not a finite number; {}", self.hint));
        }
        let above = match self.lo {
            End::Open => true,
            End::Incl(lo) => v >= lo,
            End::Excl(lo) => v > lo,
        };
        let below = match self.hi {
            End::Open => true,
            End::Incl(hi) => v <= hi,
            End::Excl(hi) => v < hi,
        };
        if above && below {
            Ok(v)
        } else {
            Err(self.hint.to_string())
        }
    }
}

/// The flag as the user typed it (`--seconds`), for the message.
fn flag_name(arg: Option<&clap::Arg>) -> String {
    match arg {
        Some(a) => match a.get_long() {
            Some(l) => format!("--{l}"),
            None => a.get_id().to_string(),
        },
        None => "the value".into(),
    }
}

fn refuse(cmd: &clap::Command, flag: &str, value: &OsStr, why: &str) -> clap::Error {
    clap::Error::raw(
        ErrorKind::ValueValidation,
        format!("{flag} {}: {why}\n", value.to_string_lossy()),
    )
    .with_cmd(cmd)
}

impl TypedValueParser for Number {
    type Value = f64;

    fn parse_ref(
        &self,
        cmd: &clap::Command,
        arg: Option<&clap::Arg>,
        value: &OsStr,
    ) -> Result<f64, clap::Error> {
        self.check(&value.to_string_lossy())
            .map_err(|why| refuse(cmd, &flag_name(arg), value, &why))
    }
}

/// A point `X,Y` of two finite numbers (pixels).
#[derive(Debug, Clone, Copy)]
pub struct Point {
    hint: &'static str,
}

/// A point `X,Y`; `hint` says what to give.
pub const fn point(hint: &'static str) -> Point {
    Point { hint }
}

impl Point {
    /// `Ok((x, y))` for two finite numbers, else the message after "--flag VALUE: ".
    pub fn check(&self, text: &str) -> Result<(f64, f64), String> {
        let (x, y) = text
            .split_once(',')
            .ok_or_else(|| format!("not X,Y; {}", self.hint))?;
        let one = |s: &str, which: &str| -> Result<f64, String> {
            match s.trim().parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                Ok(_) => Err(format!("{which} is not a finite number; {}", self.hint)),
                Err(_) => Err(format!("{which} is not a number; {}", self.hint)),
            }
        };
        Ok((one(x, "X")?, one(y, "Y")?))
    }
}

impl TypedValueParser for Point {
    type Value = (f64, f64);

    fn parse_ref(
        &self,
        cmd: &clap::Command,
        arg: Option<&clap::Arg>,
        value: &OsStr,
    ) -> Result<(f64, f64), clap::Error> {
        self.check(&value.to_string_lossy())
            .map_err(|why| refuse(cmd, &flag_name(arg), value, &why))
    }
}

/// The most worker threads `--threads` may ask for on a machine with `cores` cores: more
/// than a few per core only costs memory and switching (each thread has its own stack).
pub fn thread_cap(cores: usize) -> usize {
    4 * cores.max(1)
}

/// `requested` threads capped at [`thread_cap`], and the warning to print when capped.
pub fn capped_threads(requested: usize, cores: usize, source: &str) -> (usize, Option<String>) {
    let cap = thread_cap(cores);
    if requested > cap {
        (
            cap,
            Some(format!(
                "warning: {source} {requested} is more than 4 per core ({cores} cores): \
                 using {cap} threads"
            )),
        )
    } else {
        (requested, None)
    }
}

/// The machine's cores as the standard library sees them (1 when unknown).
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_refuse_nan_infinities_and_values_out_of_range() {
        let p = positive("give a positive duration (s)");
        assert_eq!(p.check("2.5"), Ok(2.5));
        for bad in ["NaN", "nan", "inf", "-inf", "infinity", "1e400"] {
            let e = p.check(bad).unwrap_err();
            assert!(e.starts_with("not a finite number"), "{bad}: {e}");
        }
        assert_eq!(p.check("0").unwrap_err(), "give a positive duration (s)");
        assert_eq!(p.check("-1").unwrap_err(), "give a positive duration (s)");
        assert!(p.check("ten").unwrap_err().starts_with("not a number"));
        let n = non_negative("h");
        assert_eq!(n.check("0"), Ok(0.0));
        assert!(n.check("-0.001").is_err());
        let w = within(-360.0, 360.0, "h");
        assert_eq!(w.check("-360"), Ok(-360.0));
        assert!(w.check("360.5").is_err());
        let o = inside(0.0, 1.0, "h");
        assert!(o.check("0").is_err() && o.check("1").is_err() && o.check("0.5").is_ok());
        let a = above_up_to(0.0, 10.0, "h");
        assert!(a.check("0").is_err() && a.check("10").is_ok() && a.check("10.1").is_err());
        assert_eq!(within(-1e300, 0.0, "h").check("-1e300"), Ok(-1e300));
    }

    #[test]
    fn points_need_two_finite_numbers_and_name_the_bad_one() {
        let p = point("give the drum centre in pixels, e.g. 960,540");
        assert_eq!(p.check("960, 540.5"), Ok((960.0, 540.5)));
        assert!(
            p.check("NaN,200")
                .unwrap_err()
                .starts_with("X is not a finite")
        );
        assert!(
            p.check("200,inf")
                .unwrap_err()
                .starts_with("Y is not a finite")
        );
        assert!(p.check("200").unwrap_err().starts_with("not X,Y"));
        assert!(p.check("a,1").unwrap_err().starts_with("X is not a number"));
    }

    #[test]
    fn threads_beyond_four_per_core_are_capped_with_a_warning() {
        assert_eq!(capped_threads(8, 2, "--threads"), (8, None));
        let (n, w) = capped_threads(100_000, 2, "--threads");
        assert_eq!(n, 8);
        let w = w.unwrap();
        assert!(
            w.contains("--threads 100000") && w.contains("using 8 threads"),
            "{w}"
        );
        assert_eq!(thread_cap(0), 4);
    }
}
