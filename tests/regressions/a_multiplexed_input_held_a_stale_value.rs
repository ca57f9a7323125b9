//! With an input mapped on page 0 of a multiplexed message and only page-1 frames arriving for
//! 1 s, the plant kept the stale value and raised no timeout: the timeout ran on the message,
//! and a frame of any page kept it alive. Only a frame of the supervised signal's page does now.

use rollplant::bus::BusProfile;
use rollplant::bus::supervision::{RxConfig, RxSupervisor};
use rollplant::can::Frame;

const MS: u64 = 1_000_000;

#[test]
fn a_signal_on_a_multiplexed_page_times_out_on_its_own_pages_arrivals() {
    let dbc = super::common::repo().join("tests/dbc/codec-features.dbc");
    let path =
        std::env::temp_dir().join(format!("rollplant-regress-mux-{}.toml", std::process::id()));
    std::fs::write(
        &path,
        format!(
            "dbc = \"{}\"\n[inputs.road_wheel_angle_deg]\nsignal = \"MUX_SIMPLE.P0a\"\n\
             timeout_s = 0.05\n[messages.MUX_SIMPLE]\nperiod_s = 0.01\n",
            dbc.display()
        ),
    )
    .unwrap();
    let profile = BusProfile::load(Some(&path)).unwrap();
    let _ = std::fs::remove_file(&path);
    let mut sup = RxSupervisor::new(&profile, RxConfig::default());
    let id = profile.inputs()[0].id().raw();
    // MUX_SIMPLE: the page in bits 0-3 of byte 0.
    let page = |p: u8| Frame::new(id, &[p, 0x10, 0, 0, 0, 0, 0, 0]).unwrap();
    let timed_out = |sup: &mut RxSupervisor, t: u64| {
        let mut any = false;
        sup.check_timeouts(t, |_| any = true);
        any
    };

    assert!(
        sup.accept_arrived(&page(0), 0, 0).is_ok(),
        "page 0 carries the angle"
    );
    assert!(!timed_out(&mut sup, 50 * MS));
    // Page 1 every 10 ms: accepted (a valid frame), but no news of the angle.
    let mut out_at = None;
    for k in 1..=100 {
        let t = k * 10 * MS;
        assert!(
            sup.accept_arrived(&page(1), t, t).is_ok(),
            "page 1 at {t} ns"
        );
        if out_at.is_none() && timed_out(&mut sup, t) {
            out_at = Some(t);
        }
    }
    assert_eq!(
        out_at,
        Some(60 * MS),
        "timed out 50 ms after the last page-0 frame"
    );
    // Page 0 again: fresh.
    assert!(sup.accept_arrived(&page(0), 1_010 * MS, 1_010 * MS).is_ok());
    assert!(!timed_out(&mut sup, 1_020 * MS));
}
