//! `rollplant test` kept every case's whole trace until the end: 631 MB for 1,000 cases of 0.5 s,
//! 6.2 GB for 10,000 (about 1.1 MB per simulated second). It now judges each case as soon as the
//! cases it is measured against have run and keeps its trace only for an HTML report, so memory
//! does not grow with the number of cases. Measured as a ratio in one sitting: the peak RSS of a
//! suite of 400 cases against one of 40.

use std::process::Command;

fn suite(cases: usize) -> String {
    let mut s = String::from("name = \"many\"\n");
    for k in 0..cases {
        s += &format!(
            "[[case]]\nname = \"c{k}\"\nmaneuver = \"paper-fig5\"\nspeed_kmh = {}\n\
             bar = \"passive\"\nduration_s = 0.5\n[[case.expect]]\nmetric = \"max_roll_deg\"\n\
             max = 90\n",
            40 + k % 40
        );
    }
    s
}

/// Runs a suite of `cases` cases and returns the largest peak RSS of any child so far, KiB.
fn run_and_peak_kib(cases: usize) -> i64 {
    let path = std::env::temp_dir().join(format!(
        "rollplant-regress-many-{cases}-{}.toml",
        std::process::id()
    ));
    std::fs::write(&path, suite(cases)).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_rollplant"))
        .args(["test", "--lockstep"])
        .arg(&path)
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&path);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // SAFETY: getrusage writes the struct it is given.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    assert_eq!(
        unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut usage) },
        0
    );
    usage.ru_maxrss
}

#[test]
fn memory_does_not_grow_with_the_number_of_cases() {
    // The smaller suite first: the children's peak only grows, so the second figure is the
    // larger suite's own unless the smaller one's was higher.
    let few = run_and_peak_kib(40);
    let many = run_and_peak_kib(400);
    println!("peak RSS: 40 cases {few} KiB, 400 cases {many} KiB");
    // Ten times the cases: with every trace kept this was about 8 times the memory.
    assert!(
        (many as f64) < 1.5 * few as f64,
        "400 cases peaked at {many} KiB against {few} KiB for 40"
    );
}
