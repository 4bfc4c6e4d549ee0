//! Core checks of the bounds module (no Python).

use etmpc::bounds::{self, PaperTrigger, Rule, TriggerParams};
use etmpc::BoundsError;

#[test]
fn growth_is_the_geometric_sum_and_j_at_one() {
    assert_eq!(bounds::growth(1.0, 7), 7.0);
    assert!((bounds::growth(2.0, 5) - 31.0).abs() < 1e-12);
    assert_eq!(bounds::growth(3.0, 0), 0.0);
}

#[test]
fn lz_matches_equation_17() {
    let (l, lv, lc, n) = (1.2f64, 3.0, 5.0, 6);
    let z = bounds::lz(l, lv, lc, n).unwrap();
    for (j, v) in z.iter().enumerate() {
        let p = (n - 1 - j) as i32;
        let expected = lv * l.powi(p) + lc * (l.powi(p) - 1.0) / (l - 1.0);
        assert!((v - expected).abs() < 1e-9 * expected);
    }
}

#[test]
fn unicycle_lipschitz_is_the_jacobian_norm_at_the_worst_heading() {
    let l = etmpc::systems::Unicycle::new(0.2, 0.0).unwrap().state_lipschitz(2.0).unwrap();
    // ‖I + a e₃ᵀ‖₂ with ‖a‖ = 0.4: largest root of σ² − 0.4σ − 1 = 0
    assert!((l * l - 0.4 * l - 1.0).abs() < 1e-12);
}

#[test]
fn empty_tightened_box_names_the_step() {
    let err = bounds::tighten_box(&[0.0, 0.0], &[1.0, 4.0], 0.7, 3).unwrap_err();
    assert!(matches!(err, BoundsError::InvalidArgument { arg: "j", .. }));
    assert!(err.to_string().contains("X_3"));
}

#[test]
fn paper_trigger_uses_19_then_20_21_then_lapses() {
    let p = TriggerParams {
        lz: vec![1.0, 1.0, 1.0],
        lfhat: 1.0,
        alpha: 1.0,
        w: 2.0,
        sigma: 0.5,
        bound: 0.0,
        quiet: true,
        quiet_limit: f64::INFINITY,
        terminal_radius: 0.0,
    };
    let mut t = PaperTrigger::new(p).unwrap();
    assert_eq!(t.check(&[1.0], 0.0).unwrap().rule, Rule::Initial);
    t.solved(&[1.0]).unwrap();
    let d0 = t.check(&[1.0], 0.2).unwrap();
    assert_eq!((d0.rule, d0.solve), (Rule::Eq19, false));
    assert!((d0.lhs - 0.2).abs() < 1e-15 && (d0.rhs - 0.5).abs() < 1e-15);
    let d1 = t.check(&[1.0], 9.0).unwrap();
    assert!(matches!(d1.rule, Rule::Eq20 | Rule::Eq21) && !d1.solve);
    t.check(&[1.0], 0.0).unwrap();
    assert_eq!(t.check(&[1.0], 0.0).unwrap().rule, Rule::HorizonLapse);
}

#[test]
fn invalid_sigma_is_an_error() {
    let p = TriggerParams {
        lz: vec![1.0],
        lfhat: 1.0,
        alpha: 1.0,
        w: 2.0,
        sigma: 1.5,
        bound: 0.0,
        quiet: true,
        quiet_limit: f64::INFINITY,
        terminal_radius: 0.0,
    };
    assert!(matches!(PaperTrigger::new(p), Err(BoundsError::InvalidArgument { arg: "sigma", .. })));
}
