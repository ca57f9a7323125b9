//! Sixteen idle TCP connections that never handshake locked every Foxglove viewer out: each took
//! one of the server's 16 slots. Connections in their handshake now hold at most half the slots,
//! a new one closes the oldest beyond that, and a handshake has 2 s in all.

use std::io::Read;
use std::net::TcpStream;
use std::time::Duration;

use rollplant::bus::BusProfile;
use rollplant::live::foxglove_ws::FoxgloveServer;
use rollplant::live::scene::Geometry;
use rollplant::model::VehicleParams;
use tungstenite::client::IntoClientRequest;

#[test]
fn a_viewer_gets_in_past_sixteen_idle_connections() {
    let profile = BusProfile::embedded().unwrap();
    let server = FoxgloveServer::bind(
        "127.0.0.1:0",
        &profile,
        Geometry::of(&VehicleParams::paper()),
    )
    .unwrap();
    let addr = server.local_addr();
    let idle: Vec<TcpStream> = (0..16).map(|_| TcpStream::connect(addr).unwrap()).collect();
    // Let the acceptor take them all.
    std::thread::sleep(Duration::from_millis(300));

    let stream = TcpStream::connect(addr).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    let mut request = format!("ws://{addr}").into_client_request().unwrap();
    request.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        "foxglove.websocket.v1".parse().unwrap(),
    );
    let (mut ws, _) = tungstenite::client::client(request, stream)
        .unwrap_or_else(|e| panic!("the viewer was kept out: {e}"));
    let first = ws.read().unwrap();
    assert!(first.to_text().unwrap().contains("serverInfo"), "{first:?}");
    // The idle ones beyond the pending limit were closed: reading them ends.
    let closed = idle
        .into_iter()
        .filter_map(|mut s| {
            s.set_read_timeout(Some(Duration::from_secs(3))).unwrap();
            let mut b = [0u8; 1];
            // Closed: end of stream or a reset; a read timeout is still open.
            let closed = match s.read(&mut b) {
                Ok(n) => n == 0,
                Err(e) => !matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ),
            };
            closed.then_some(())
        })
        .count();
    assert_eq!(
        closed, 16,
        "every idle connection is closed by its deadline"
    );
}
