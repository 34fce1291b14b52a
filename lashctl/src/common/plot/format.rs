//! Number formats of tick labels and legends: as many decimals as needed, no trailing
//! zeros, a true minus sign.

/// Tick labels for an axis of `span`: as many decimals as the ticks need, no trailing zeros,
/// a true minus sign; scientific beyond 1e5 or below 1e-4.
pub(super) fn tick_formatter(span: f64) -> impl Fn(&f64) -> String {
    move |v: &f64| {
        let v = *v;
        let size = v.abs().max(span);
        let text = if !(1e-4..1e5).contains(&size) {
            format!("{v:.2e}")
        } else {
            let decimals = (2.0 - span.log10().floor()).clamp(0.0, 9.0) as usize;
            trim_zeros(format!("{v:.decimals$}"))
        };
        true_minus(text)
    }
}

/// A frequency tick label: 0.1, 1, 10, 1000; scientific far from 1.
pub(super) fn fmt_frequency(w: f64) -> String {
    if !(1e-3..1e6).contains(&w) {
        return true_minus(format!("{w:.0e}"));
    }
    let decimals = (-w.log10().floor()).clamp(0.0, 3.0) as usize;
    trim_zeros(format!("{w:.decimals$}"))
}

/// A value for a legend, four significant digits.
pub(super) fn fmt_value(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    if !(1e-3..1e6).contains(&v.abs()) {
        return true_minus(format!("{v:.3e}"));
    }
    let decimals = (3.0 - v.abs().log10().floor()).clamp(0.0, 6.0) as usize;
    true_minus(trim_zeros(format!("{v:.decimals$}")))
}

/// A margin in dB or degrees, one decimal.
pub(super) fn fmt_value_1(v: f64) -> String {
    true_minus(format!("{v:.1}"))
}

fn trim_zeros(s: String) -> String {
    if s.contains('.') && !s.contains('e') {
        let t = s.trim_end_matches('0').trim_end_matches('.');
        if t == "-0" { "0".into() } else { t.into() }
    } else {
        s
    }
}

fn true_minus(s: String) -> String {
    s.replace('-', "−")
}
