use super::*;
use crate::{SimHand, SimHandConfig, SimJoint};

const LIMIT: JointLimit = JointLimit::new(0.0, 1.5);

fn ms(v: u64) -> Duration {
    Duration::from_millis(v)
}

/// Two free joints starting at 0.2 rad, a fast servo, wrapped with a 2 rad/s safety limit.
fn limited() -> SafetyLimits<SimHand> {
    let mut cfg = SimHandConfig::with_defaults(vec![SimJoint::free(LIMIT, 0.2), SimJoint::free(LIMIT, 0.2)]);
    cfg.max_velocity_rad_s = 100.0;
    SafetyLimits::new(SimHand::new(cfg), vec![LIMIT; 2], 2.0).unwrap()
}

#[test]
fn construction_checks_the_limits_and_the_speed() {
    let hand = || SimHand::new(SimHandConfig::with_defaults(vec![SimJoint::free(LIMIT, 0.0)]));
    let err = SafetyLimits::new(hand(), vec![LIMIT; 2], 1.0).unwrap_err();
    assert_eq!(err, HandError::WrongLength { expected: 1, got: 2 });
    let err = SafetyLimits::new(hand(), vec![JointLimit::new(0.0, f32::NAN)], 1.0).unwrap_err();
    assert!(matches!(err, HandError::Joint { joint: 0, .. }), "{err}");
    assert!(matches!(SafetyLimits::new(hand(), vec![LIMIT], 0.0), Err(HandError::Config(_))));
    assert!(matches!(SafetyLimits::new(hand(), vec![LIMIT], f32::NAN), Err(HandError::Config(_))));
    assert!(SafetyLimits::new(hand(), vec![LIMIT], f32::INFINITY).is_ok());
}

#[test]
fn targets_are_clamped_to_the_limits() {
    let mut hand = limited();
    hand.command(ms(0), &[2.0, -1.0]).unwrap();
    assert_eq!(hand.inner().targets_rad(), vec![1.5, 0.0]);
    assert_eq!(hand.counters(), SafetyCounters { clamped: 2, ..Default::default() });
    assert_eq!(hand.last_command_rad(), Some(&[1.5, 0.0][..]));
}

#[test]
fn steps_are_rate_limited_from_the_second_command_on() {
    let mut hand = limited();
    hand.command(ms(0), &[1.0, 0.2]).unwrap(); // first: clamped only
    assert_eq!(hand.inner().targets_rad(), vec![1.0, 0.2]);
    hand.command(ms(100), &[0.0, 1.4]).unwrap(); // 0.1 s at 2 rad/s: at most 0.2 rad
    let t = hand.inner().targets_rad();
    assert!((t[0] - 0.8).abs() < 1e-6 && (t[1] - 0.4).abs() < 1e-6, "{t:?}");
    assert_eq!(hand.counters().rate_limited, 2);
    hand.command(ms(100), &[0.0, 1.4]).unwrap(); // no time passed: held
    assert_eq!(hand.inner().targets_rad(), t);
    hand.command(ms(50), &[0.0, 1.4]).unwrap(); // time went backwards: held, and the clock is not rewound
    assert_eq!(hand.inner().targets_rad(), t);
    hand.command(ms(150), &[0.75, 0.45]).unwrap(); // small steps pass unchanged
    let t = hand.inner().targets_rad();
    assert!((t[0] - 0.75).abs() < 1e-6 && (t[1] - 0.45).abs() < 1e-6, "{t:?}");
    assert_eq!(hand.counters().rate_limited, 6);
    assert_eq!(hand.counters().clamped, 0);
}

#[test]
fn non_finite_targets_hold_the_last_command() {
    let mut hand = limited();
    hand.command(ms(0), &[1.0, 0.5]).unwrap();
    hand.command(ms(10), &[f32::NAN, f32::INFINITY]).unwrap();
    assert_eq!(hand.inner().targets_rad(), vec![1.0, 0.5]);
    assert_eq!(hand.counters().non_finite, 2);
    assert_eq!(hand.counters().clamped, 0, "the infinity is replaced, not clamped");
}

#[test]
fn a_non_finite_first_target_holds_the_measured_position() {
    let mut hand = limited();
    hand.command(ms(0), &[f32::NAN, 1.0]).unwrap(); // no reading yet: reads the driver
    assert_eq!(hand.inner().targets_rad(), vec![0.2, 1.0]);

    let mut hand = limited();
    hand.inner_mut().command(ms(0), &[0.9, 0.9]).unwrap(); // behind the limits' back
    hand.read(ms(500)).unwrap();
    hand.command(ms(600), &[f32::NEG_INFINITY, 0.0]).unwrap();
    assert_eq!(hand.inner().targets_rad(), vec![0.9, 0.0]);
    assert_eq!(hand.counters().non_finite, 1);
}

/// A driver whose reads always fail (a hand whose port is gone).
struct Unreadable(SimHand);

impl HandDriver for Unreadable {
    fn joint_count(&self) -> usize {
        self.0.joint_count()
    }
    fn read(&mut self, _now: Duration) -> Result<HandReading, HandError> {
        Err(HandError::Io("port closed".to_owned()))
    }
    fn command(&mut self, now: Duration, targets_rad: &[f32]) -> Result<(), HandError> {
        self.0.command(now, targets_rad)
    }
}

#[test]
fn a_failed_fallback_read_rejects_the_command() {
    let mut hand = SafetyLimits::new(Unreadable(limited().into_inner()), vec![LIMIT; 2], 2.0).unwrap();
    let err = hand.command(ms(0), &[f32::NAN, 1.0]).unwrap_err();
    assert_eq!(err, HandError::Io("port closed".to_owned()));
    assert_eq!(hand.inner().0.targets_rad(), vec![0.2, 0.2]);
    assert_eq!(hand.counters(), SafetyCounters::default());
    assert!(hand.read(ms(0)).is_err(), "read passes driver errors through");
}

#[test]
fn joint_faults_are_passed_through() {
    let mut hand = limited();
    hand.inner_mut().set_fault(0, Some("no status packet".to_owned()));
    let r = hand.read(ms(10)).unwrap();
    assert_eq!(r.faults, vec![crate::JointFault { joint: 0, id: None, reason: "no status packet".to_owned() }]);
    assert_eq!(r.positions_rad, vec![0.2, 0.2]);
    // A faulted reading still gives the fallback for non-finite targets.
    hand.command(ms(20), &[f32::NAN, 1.0]).unwrap();
    assert_eq!(hand.inner().targets_rad(), vec![0.2, 1.0]);
}

#[test]
fn wrong_length_commands_are_rejected_and_not_sent() {
    let mut hand = limited();
    hand.command(ms(0), &[0.5, 0.5]).unwrap();
    assert_eq!(hand.command(ms(10), &[1.0]), Err(HandError::WrongLength { expected: 2, got: 1 }));
    assert_eq!(hand.command(ms(10), &[1.0; 3]).unwrap_err().to_string(), "wrong number of joints: expected 2, got 3");
    assert_eq!(hand.inner().targets_rad(), vec![0.5, 0.5]);
    assert_eq!(hand.counters().rejected, 2);
}

#[test]
fn boxed_drivers_can_be_wrapped() {
    let cfg = SimHandConfig::with_defaults(vec![SimJoint::free(LIMIT, 0.0)]);
    let boxed: Box<dyn HandDriver> = Box::new(SimHand::new(cfg));
    let mut hand = SafetyLimits::new(boxed, vec![LIMIT], 8.0).unwrap();
    assert_eq!(hand.joint_count(), 1);
    hand.command(ms(0), &[3.0]).unwrap();
    assert_eq!(hand.read(ms(1000)).unwrap().positions_rad, vec![1.5]);
}
