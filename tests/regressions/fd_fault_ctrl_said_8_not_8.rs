//! An 8-byte CAN FD FAULT_CTRL frame was refused with "it has 8 data bytes, not 8". It now says
//! what is wrong: FAULT_CTRL is a classic frame.

use rollplant::can::{CanId, Frame};
use rollplant::plant::fault_ctrl::{FaultCtrl, fault_ctrl_id};

#[test]
fn an_fd_fault_ctrl_frame_is_refused_as_fd() {
    let id: CanId = fault_ctrl_id();
    let fd = Frame::fd(id, &[0; 8], false).unwrap();
    let e = FaultCtrl::decode(&fd).unwrap_err().to_string();
    assert!(
        e.contains("CAN FD") && !e.contains("8 data bytes, not 8"),
        "{e}"
    );
    let short = Frame::new(id.raw(), &[0; 4]).unwrap();
    let e = FaultCtrl::decode(&short).unwrap_err().to_string();
    assert!(e.contains("4 data bytes, not 8"), "{e}");
}
