//! Runs a UDP multicast test inside a fresh network namespace, with its own loopback and one
//! veth pair, so the datagrams never leave it.
//!
//! Why: with the host's network, multicast goes out of the default interface (TTL 1, but still
//! onto the LAN), and any python-can bus elsewhere on the LAN would talk into the test. In the
//! namespace the datagrams stay on `lo` and the test hears only itself. Requires util-linux
//! `unshare` (user and network namespaces), iproute2 `ip`, `sysctl` and the veth driver.

use std::process::Command;

const INSIDE: &str = "ROLLPLANT_TEST_IN_NETNS";

/// Set up inside the namespace. IPv4 multicast works over `lo` once it is routed there, but
/// Linux does not deliver IPv6 multicast sent over `lo` (the datagram leaves, Udp6InDatagrams
/// stays 0), so IPv6 goes over a veth pair, as it goes over eth0 on a normal host. The link comes
/// up asynchronously: joining the IPv6 group before it is up fails with ENODEV (seen in CI on a
/// loaded machine), so the set-up waits for it (up to 2 s; `ip`, since /sys is the host's in the namespace).
const SETUP: &str = "set -e; ip link set lo up; ip link set lo multicast on; \
     ip route add 224.0.0.0/4 dev lo; \
     ip link add rp0 type veth peer name rp1; \
     sysctl -qw net.ipv6.conf.rp0.accept_dad=0 net.ipv6.conf.rp1.accept_dad=0; \
     ip -6 addr add fd00:726f:6c6c::1/64 dev rp0 nodad; \
     ip link set rp1 up; ip link set rp0 up; \
     for i in $(seq 100); do ip -o link show rp0 | grep -q 'state UP' && break; sleep 0.02; done; \
     exec \"$@\"";

/// Returns true in the namespace (run the test body); otherwise re-runs test `name` of this binary
/// in a new namespace, fails if it failed there, and returns false.
pub fn enter(name: &str) -> bool {
    if std::env::var_os(INSIDE).is_some() {
        return true;
    }
    let exe = std::env::current_exe().expect("test binary path");
    let out = Command::new("unshare")
        .args(["--net", "--map-root-user", "sh", "-c", SETUP, "sh"])
        .arg(exe)
        .args([name, "--exact", "--nocapture", "--test-threads=1"])
        .env(INSIDE, "1")
        .output()
        .unwrap_or_else(|e| {
            panic!("cannot run `unshare` for an isolated network namespace ({e}); install util-linux and iproute2")
        });
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    // Shown with --nocapture or on failure: the figures the test printed inside.
    print!("{stdout}");
    eprint!("{stderr}");
    assert!(
        out.status.success(),
        "{name} failed inside its network namespace ({}); if unshare itself failed, this \
         machine does not allow user+network namespaces (see stderr above)",
        out.status
    );
    assert!(
        stdout.contains("test result: ok. 1 passed"),
        "{name} did not run inside the namespace"
    );
    false
}
