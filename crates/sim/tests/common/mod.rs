//! What the runtime tests share: the runtime's plain-data view of a synthesis result.

/// The matrices of an observer and a controller design as the runtime takes them.
#[allow(dead_code)] // not every test crate that includes `common` runs the runtime
pub fn designed_law<'a>(
    o: &'a synth::observer::ObserverDesign,
    c: &'a synth::controller::ControllerDesign,
) -> sim::runtime::DesignedLaw<'a> {
    sim::runtime::DesignedLaw {
        t: &o.t,
        m: &o.m,
        b_bar: &o.b_bar,
        n: &o.n,
        h: &o.h,
        k: &c.k,
        measured_premise: None,
        outputs: None,
    }
}

/// A designed bank hypothesis as the runtime's bank takes it (what
/// `pipeline::esc::runtime_members` builds, which these tests cannot depend on).
#[allow(dead_code)] // not every test crate that includes `common` runs a bank
pub fn bank_member(h: &synth::bank::HypothesisDesign) -> sim::bank::BankMember<'_> {
    sim::bank::BankMember {
        sensors: &h.sensors,
        t: &h.observer.t,
        m: &h.observer.m,
        b_bar: &h.observer.b_bar,
        n: &h.observer.n,
        h: &h.observer.h,
        u: &h.u,
    }
}
