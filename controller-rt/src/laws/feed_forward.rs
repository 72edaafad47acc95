//! Example law (ARCHITECTURE.md, "How to add a controller"): the eq. 36
//! clamp force for the clutch torque of the desired acceleration — eq. 43
//! without the pulse.

use super::{Actuation, Law, LawOutput, Registered, Step};
use crate::calibration::Calibration;

pub const LAW: Registered = Registered {
    name: "feed-forward",
    describe: "example: the eq. 36 force for the desired acceleration",
    build: |_, _| Ok(Box::new(FeedForward)),
};

#[derive(Debug)]
pub struct FeedForward;

impl Law for FeedForward {
    fn act(&mut self, cal: &Calibration, s: &Step, cmd: &mut Actuation) -> LawOutput {
        cmd.clamp_force_n = cal.clamp_for_torque(s.predicted_torque_nm);
        cmd.clutch_torque_limit_nm = cmd.clamp_force_n * cal.torque_per_n;
        LawOutput::default()
    }
}
