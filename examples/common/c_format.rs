//! C's `printf` conversions the SUNDIALS examples use, so a port prints what the C program
//! prints, byte for byte. Shared by the examples with `#[path]`.
#![allow(dead_code)]

/// `%.{prec}e`: the exponent has a sign and at least two digits.
pub fn exp(x: f64, prec: usize) -> String {
    let s = format!("{x:.prec$e}");
    let (mantissa, exponent) = s.split_once('e').expect("`{:e}` always has an exponent");
    let exponent: i32 = exponent.parse().expect("`{:e}` exponents are integers");
    let sign = if exponent < 0 { '-' } else { '+' };
    format!("{mantissa}e{sign}{:02}", exponent.abs())
}

/// `%{width}.{prec}e`.
pub fn exp_w(x: f64, width: usize, prec: usize) -> String {
    format!("{:>width$}", exp(x, prec))
}

/// `%{width}.{prec}f` (Rust and glibc both round the exact binary value to nearest, ties to
/// even, so the digits agree).
pub fn fixed_w(x: f64, width: usize, prec: usize) -> String {
    format!("{x:>width$.prec$}")
}

/// `%.{prec}g`.
pub fn general(x: f64, prec: usize) -> String {
    if x == 0.0 {
        return "0".into();
    }
    let prec = prec.max(1);
    let sci = format!("{x:.*e}", prec - 1);
    let exponent: i32 = sci
        .split_once('e')
        .map_or(0, |(_, e)| e.parse().unwrap_or(0));
    let strip = |s: String| {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    if exponent < -4 || exponent >= prec as i32 {
        let s = exp(x, prec - 1);
        let (m, e) = s.split_once('e').expect("exp has an exponent");
        format!("{}e{e}", strip(m.to_string()))
    } else {
        let decimals = (prec as i32 - 1 - exponent).max(0) as usize;
        strip(format!("{x:.decimals$}"))
    }
}

/// `%g`.
pub fn g(x: f64) -> String {
    general(x, 6)
}
