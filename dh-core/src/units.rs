//! Unit conversions for the edges of the framework.
//!
//! Everything inside dh is SI (Pa, m, m^3/s, N, kg, s). Scenario files, the command line
//! and reports accept and print human units; these helpers are the only place where the
//! factors live.

/// Pascals per megapascal.
pub const PA_PER_MPA: f64 = 1e6;
/// Pascals per bar.
pub const PA_PER_BAR: f64 = 1e5;
/// Metres per millimetre.
pub const M_PER_MM: f64 = 1e-3;
/// Cubic metres per second in one litre per minute.
pub const M3S_PER_LPM: f64 = 1e-3 / 60.0;

/// Megapascals to pascals.
pub fn mpa(value: f64) -> f64 {
    value * PA_PER_MPA
}

/// Pascals to megapascals.
pub fn to_mpa(pascals: f64) -> f64 {
    pascals / PA_PER_MPA
}

/// Bar to pascals.
pub fn bar(value: f64) -> f64 {
    value * PA_PER_BAR
}

/// Pascals to bar.
pub fn to_bar(pascals: f64) -> f64 {
    pascals / PA_PER_BAR
}

/// Millimetres to metres.
pub fn mm(value: f64) -> f64 {
    value * M_PER_MM
}

/// Metres to millimetres.
pub fn to_mm(metres: f64) -> f64 {
    metres / M_PER_MM
}

/// Litres per minute to cubic metres per second.
pub fn lpm(value: f64) -> f64 {
    value * M3S_PER_LPM
}

/// Cubic metres per second to litres per minute.
pub fn to_lpm(m3_per_s: f64) -> f64 {
    m3_per_s / M3S_PER_LPM
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conversions_round_trip() {
        assert_eq!(mpa(10.0), 1e7);
        assert_eq!(bar(100.0), 1e7);
        assert!((to_mpa(mpa(3.5)) - 3.5).abs() < 1e-12);
        assert!((to_bar(bar(2.0)) - 2.0).abs() < 1e-12);
        assert!((to_mm(mm(0.52)) - 0.52).abs() < 1e-12);
        assert!((lpm(1.3) - 2.1666666666666667e-5).abs() < 1e-18);
        assert!((to_lpm(lpm(1.3)) - 1.3).abs() < 1e-12);
    }
}
