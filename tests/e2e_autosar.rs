//! rollplant's AUTOSAR E2E Profile 1 and 2 checksums agree with the `autosar-e2e` Python package
//! (an independent C implementation) on random frames of 2 to 64 bytes, every counter value and
//! random DataIDs. Needs `.venv` from `scripts/python-env.sh`; fails with that instruction
//! without it.

mod common;

use rollplant::can::e2e::{Profile, Protection};
use serde_json::json;

#[test]
fn profiles_1_and_2_agree_with_autosar_e2e() {
    let mut seed = 0x0123_4567_89AB_CDEFu64;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    let mut cases = Vec::new();
    let mut ours = Vec::new();
    for k in 0..400 {
        let len = [2usize, 3, 8, 12, 32, 64][k % 6];
        let mut data: Vec<u8> = (0..len).map(|_| next() as u8).collect();
        let counter = (k % 16) as u8;
        data[1] = (data[1] & 0xF0) | counter;
        let p1 = k % 2 == 0;
        let protection = Protection {
            profile: if p1 {
                Profile::AutosarP1
            } else {
                Profile::AutosarP2
            },
            checksum_byte: Some(0),
            data_id: next() as u16,
            data_ids: std::array::from_fn(|_| next() as u8),
        };
        // Profile 1 counts 0-14.
        if p1 && counter == 15 {
            continue;
        }
        data[0] = 0;
        ours.push(protection.checksum(&data, u64::from(counter)));
        let hex = |b: &[u8]| b.iter().map(|x| format!("{x:02x}")).collect::<String>();
        cases.push(json!({
            "profile": if p1 { "p1" } else { "p2" },
            "data": hex(&data),
            "data_id": protection.data_id,
            "data_ids": hex(&protection.data_ids),
        }));
    }
    let theirs = common::run_json("e2e_autosar.py", &[], &json!(cases));
    let theirs: Vec<u8> = theirs
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap() as u8)
        .collect();
    assert_eq!(theirs.len(), ours.len());
    for (k, (a, b)) in ours.iter().zip(&theirs).enumerate() {
        assert_eq!(a, b, "case {k}: {}", cases[k]);
    }
    println!(
        "{} Profile 1 and 2 checksums agree with autosar-e2e",
        ours.len()
    );
}
