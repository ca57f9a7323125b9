//! `docs/commands.md`, the reference of every command and option, is generated from the clap
//! definitions (each command's `--help`), so it cannot drift from the program: this test fails
//! when it is stale, and `ROLLPLANT_BLESS=1 cargo test --test commands_reference` rewrites it.

mod common;

use clap::CommandFactory;
use rollplant::commands::Cli;

/// Every command's long help, depth first, as markdown.
fn reference() -> String {
    let mut cli = Cli::command();
    cli.build();
    let mut out = String::from(
        "# rollplant commands\n\n\
         Generated from the program's own `--help` by `tests/commands_reference.rs`; do not edit \
         by hand (`ROLLPLANT_BLESS=1 cargo test --test commands_reference` rewrites it).\n\n",
    );
    walk(&cli, "rollplant", &mut out);
    out
}

fn walk(cmd: &clap::Command, path: &str, out: &mut String) {
    let help = cmd.clone().render_long_help().to_string();
    let help: Vec<&str> = help.lines().map(str::trim_end).collect();
    out.push_str(&format!(
        "## `{path}`\n\n```text\n{}\n```\n\n",
        help.join("\n").trim_end()
    ));
    for sub in cmd.get_subcommands().filter(|s| s.get_name() != "help") {
        walk(sub, &format!("{path} {}", sub.get_name()), out);
    }
}

#[test]
fn the_commands_reference_is_generated_from_clap() {
    let file = common::repo().join("docs/commands.md");
    let want = reference();
    if std::env::var_os("ROLLPLANT_BLESS").is_some() {
        std::fs::write(&file, &want).unwrap();
    }
    let have = std::fs::read_to_string(&file).unwrap_or_default();
    assert!(
        have == want,
        "{} is stale (a command or an option changed): rewrite it with \
         `ROLLPLANT_BLESS=1 cargo test --test commands_reference`",
        file.display()
    );
    for command in [
        "simulate",
        "bench",
        "test",
        "bus check",
        "ecu",
        "jitter",
        "replay",
    ] {
        assert!(
            want.contains(&format!("## `rollplant {command}`")),
            "{command}"
        );
    }
}
