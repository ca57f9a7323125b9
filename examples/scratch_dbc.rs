fn main() {
    for p in std::env::args().skip(1) {
        let bytes = std::fs::read(&p).unwrap();
        let text = String::from_utf8_lossy(&bytes);
        match can_dbc::Dbc::try_from(text.as_ref()) {
            Ok(d) => {
                let sigs: usize = d.messages.iter().map(|m| m.signals.len()).sum();
                let ext = d
                    .messages
                    .iter()
                    .filter(|m| matches!(m.id, can_dbc::MessageId::Extended(_)))
                    .count();
                let big = d.messages.iter().filter(|m| m.size > 8).count();
                let mux = d
                    .messages
                    .iter()
                    .filter(|m| {
                        m.signals
                            .iter()
                            .any(|s| s.multiplexer_indicator != can_dbc::MultiplexIndicator::Plain)
                    })
                    .count();
                println!(
                    "{p}: ok {} msgs {sigs} sigs ext {ext} >8B {big} mux {mux} extmux {} valtype {} utf8 {}",
                    d.messages.len(),
                    d.extended_multiplex.len(),
                    d.signal_extended_value_type_list.len(),
                    std::str::from_utf8(&bytes).is_ok()
                );
            }
            Err(e) => println!("{p}: ERR {e}"),
        }
    }
}
