//! Orientation decoding from bins and the ψ(μ, σ) training target.
use hpps::orientation::{circular_gaussian_target, decode, normalized, Refine};
use hpps::pose::angle_diff;
use std::f64::consts::PI;

#[test]
fn target_matches_the_paper_formula() {
    let t = circular_gaussian_target(360, 10.0, 4.0).unwrap();
    let psi = |d: f64| (-(d * d) / 32.0).exp() / ((2.0 * PI).sqrt() * 4.0);
    assert!((t[10] - psi(0.0)).abs() < 1e-15);
    assert!((t[14] - psi(4.0)).abs() < 1e-15);
    // Circular distance: bin 355 is 15° from 10°.
    assert!((t[355] - psi(15.0)).abs() < 1e-15);
    let s: f64 = t.iter().sum();
    assert!((s - 1.0).abs() < 1e-6, "1° bins sum to ~1, got {s}");
    assert!(circular_gaussian_target(360, 10.0, 0.0).is_err());
    assert!(circular_gaussian_target(1, 10.0, 3.0).is_err());
}

#[test]
fn log_parabola_recovers_sub_bin_angles_including_wrap() {
    for bins in [72usize, 360] {
        for tau in [0.0, 0.3, 17.26, 179.9, 271.4, 359.7, -12.5] {
            let t = circular_gaussian_target(bins, tau, 2.0 * 360.0 / bins as f64).unwrap();
            let est = decode(&normalized(t), Refine::LogParabola).unwrap();
            let err = angle_diff(est.yaw, tau.to_radians()).abs();
            assert!(err < 1e-9, "bins {bins} tau {tau}: err {err}");
            let sigma_deg = est.sigma.to_degrees();
            assert!((sigma_deg - 2.0 * 360.0 / bins as f64).abs() < 1e-6, "σ {sigma_deg}");
            let am = decode(&circular_gaussian_target(bins, tau, 5.0).unwrap(), Refine::Argmax).unwrap();
            assert!(angle_diff(am.yaw, tau.to_radians()).abs() <= PI / bins as f64 + 1e-12);
            let cm = decode(
                &circular_gaussian_target(bins, tau, 5.0).unwrap(),
                Refine::CircularMean { half_window: bins / 12 },
            )
            .unwrap();
            assert!(angle_diff(cm.yaw, tau.to_radians()).abs() < 0.02, "circular mean bins {bins} tau {tau}");
        }
    }
}

#[test]
fn bad_distributions_are_errors() {
    assert!(decode(&[], Refine::Argmax).is_err());
    assert!(decode(&[0.0; 36], Refine::Argmax).is_err());
    let mut v = vec![0.1; 36];
    v[3] = f64::NAN;
    let e = decode(&v, Refine::LogParabola).unwrap_err().to_string();
    assert!(e.contains("orientation[3]"), "{e}");
    v[3] = -0.2;
    assert!(decode(&v, Refine::LogParabola).is_err());
}

#[test]
fn standard_decode_sigma_follows_the_spread() {
    use hpps::orientation::decode_standard;
    // A Gaussian peak: σ close to its width, the mean on the peak.
    for sd in [3.0f64, 8.0, 20.0] {
        let t = normalized(circular_gaussian_target(360, 123.4, sd).unwrap());
        let e = decode_standard(&t).unwrap();
        assert!((e.sigma.to_degrees() - sd).abs() < 0.05 * sd + 0.1, "σ {} for {sd}", e.sigma.to_degrees());
        assert!(angle_diff(e.yaw, 123.4f64.to_radians()).abs() < 0.01);
    }
    // Flat: as unsure as it gets (not the bin width's 0.29°).
    let flat = decode_standard(&vec![1.0; 360]).unwrap();
    assert!((flat.sigma - PI).abs() < 1e-9, "{}", flat.sigma);
    // Two equal peaks 180° apart (front or rear): also unsure.
    let mut two = circular_gaussian_target(360, 30.0, 4.0).unwrap();
    for (a, b) in two.iter_mut().zip(circular_gaussian_target(360, 210.0, 4.0).unwrap()) {
        *a += b;
    }
    assert!(decode_standard(&two).unwrap().sigma > 1.5);
}
