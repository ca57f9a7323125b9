//! What the kernel says about a received datagram or frame in its control messages: the
//! receive timestamp (`SO_TIMESTAMPNS`) and the socket's cumulative drop count (`SO_RXQ_OVFL`).
//! Shared by the socketcan and udp_multicast transports, which both read with `recvmsg`.

use std::time::{Duration, SystemTime, UNIX_EPOCH};

use nix::sys::socket::{ControlMessageOwned, RecvMsg};

use super::Counters;

/// The receive timestamp (CLOCK_REALTIME) and the kernel's cumulative drop count of `msg`, when
/// it carries them.
pub(super) fn parse<S>(msg: &RecvMsg<'_, '_, S>) -> (Option<SystemTime>, Option<u32>) {
    let (mut timestamp, mut drops) = (None, None);
    if let Ok(cmsgs) = msg.cmsgs() {
        for c in cmsgs {
            match c {
                ControlMessageOwned::ScmTimestampns(ts) => {
                    timestamp = Some(
                        UNIX_EPOCH
                            + Duration::new(
                                ts.tv_sec().max(0) as u64,
                                ts.tv_nsec().clamp(0, 999_999_999) as u32,
                            ),
                    );
                }
                ControlMessageOwned::RxqOvfl(n) => drops = Some(n),
                _ => {}
            }
        }
    }
    (timestamp, drops)
}

/// Counts the drops new in `total` (cumulative since the socket was created, wrapping) into
/// `counters`, with `seen` the total counted so far.
pub(super) fn count_drops(counters: &mut Counters, seen: &mut u32, total: Option<u32>) {
    if let Some(n) = total {
        counters.rx_overflow_drops += u64::from(n.wrapping_sub(*seen));
        *seen = n;
    }
}
