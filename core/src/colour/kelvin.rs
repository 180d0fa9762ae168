//! Fixture colours given as a correlated colour temperature: the Planckian locus in CIE xy
//! (Kim et al. 2002 cubic fit, 1667 K – 25000 K) with an optional tint as Δuv off the locus.

/// CIE XYZ (Y = 1) of a black body at `kelvin`, moved `tint` Δuv (CIE 1960) off the locus;
/// positive tint is towards green. Errors outside 1667–25000 K.
pub fn kelvin_to_xyz(kelvin: f64, tint: f64) -> super::ColourResult<[f64; 3]> {
    if !(1667.0..=25000.0).contains(&kelvin) {
        return Err(super::ColourError::Temperature { kelvin });
    }
    let uv = |t: f64| {
        let (x, y) = planckian_xy(t);
        let d = -2.0 * x + 12.0 * y + 3.0;
        (4.0 * x / d, 6.0 * y / d)
    };
    let (u0, v0) = uv(kelvin);
    let (u1, v1) = uv(kelvin + 1.0);
    let (du, dv) = (u1 - u0, v1 - v0);
    let length = du.hypot(dv);
    // The locus runs towards lower u and v as temperature rises; the normal (-dv, du) points to
    // green (above the locus) for a positive tint.
    let (nu, nv) = (-dv / length, du / length);
    let (nu, nv) = if nv < 0.0 { (-nu, -nv) } else { (nu, nv) };
    let (u, v) = (u0 + tint * nu, v0 + tint * nv);
    let d = 2.0 * u - 8.0 * v + 4.0;
    let (x, y) = (3.0 * u / d, 2.0 * v / d);
    Ok([x / y, 1.0, (1.0 - x - y) / y])
}

fn planckian_xy(t: f64) -> (f64, f64) {
    let (t2, t3) = (t * t, t * t * t);
    let x = if t <= 4000.0 {
        -0.2661239e9 / t3 - 0.2343589e6 / t2 + 0.8776956e3 / t + 0.179910
    } else {
        -3.0258469e9 / t3 + 2.1070379e6 / t2 + 0.2226347e3 / t + 0.240390
    };
    let (x2, x3) = (x * x, x * x * x);
    let y = if t <= 2222.0 {
        -1.1063814 * x3 - 1.34811020 * x2 + 2.18555832 * x - 0.20219683
    } else if t <= 4000.0 {
        -0.9549476 * x3 - 1.37418593 * x2 + 2.09137015 * x - 0.16748867
    } else {
        3.0817580 * x3 - 5.87338670 * x2 + 3.75112997 * x - 0.37001483
    };
    (x, y)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_points_on_the_locus() {
        // Illuminant A is a 2856 K black body: x = 0.44757, y = 0.40745.
        let [x, y, z] = kelvin_to_xyz(2856.0, 0.0).unwrap();
        let sum = x + y + z;
        assert!((x / sum - 0.44757).abs() < 5e-4 && (y / sum - 0.40745).abs() < 5e-4, "{}, {}", x / sum, y / sum);
        assert!(kelvin_to_xyz(1000.0, 0.0).is_err());
    }

    #[test]
    fn positive_tint_is_greener() {
        let plain = kelvin_to_xyz(5600.0, 0.0).unwrap();
        let green = kelvin_to_xyz(5600.0, 0.01).unwrap();
        let y_share = |v: [f64; 3]| v[1] / (v[0] + v[1] + v[2]);
        assert!(y_share(green) > y_share(plain));
    }
}
