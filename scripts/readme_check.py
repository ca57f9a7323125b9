#!/usr/bin/env python3
"""Runs every command of the README's shell blocks that can run on a machine without kernel CAN,
as written, and checks that each exits as a user would expect; lists the ones it cannot run, with
why. The README cannot drift from the program without this failing.

Usage: scripts/readme_check.py [README.md] [--rollplant target/release/rollplant]

- `cargo run --release -- ARGS` runs the built binary with ARGS (scripts/readme-check.sh builds it).
- rollplant runs in a scratch folder that links the repository's hil-config, dbc, examples,
  scripts and .venv, so what it writes (out/, run.csv, bench.mcap) stays out of the checkout;
  the repository's scripts (scripts/main.sh, scripts/python-env.sh) run in the checkout.
- A command that runs until Ctrl-C (`run` without `--duration`) or for longer than a check needs
  is shortened where the README says it may be (`--duration`, `jitter --seconds`), and says so.
- A `run` followed in its block by the command that talks to it ("in two shells") runs in the
  background until that command ends, then gets SIGINT, as Ctrl-C would.
- A file of your own the README names (`my-rule.csv`, `my.toml`) is a copy of a shipped one.
- Exit status 0 is expected; a real-time campaign may also exit 1 (a case failed: on a shared
  machine a failed verdict can be a stall of the machine's, which tests/campaign.rs judges), but
  it must print its verdicts.
- A table of figures whose lead paragraph names one command of a deterministic kind
  (`reproduce`, `analyze`, `simulate`, `road check`, `test ... --lockstep`) is compared with that
  command's output: each row verbatim where the command prints the same table, otherwise every
  number of the table must be among the output's; tables of figures measured on a machine
  (timings, jitter) are listed as not compared, with why.
Exit status 1 if any command failed or any figure differs.
"""

import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TIMEOUT_S = 300

# Why a command cannot run here, by what it contains.
CANNOT = [
    (lambda a: "socketcan" in a or "can0" in a or "vcan0" in a,
     "needs kernel CAN (can0/vcan0): tests/kernel_can.rs runs these paths in the QEMU VM"),
    (lambda a: a[:1] == ["scripts/test.sh"],
     "the whole test suite: CI runs it, and this check from it"),
]


def commands(readme: str):
    """(line, block number, argv, comment) of each command in the README's sh blocks."""
    out = []
    for block, m in enumerate(re.finditer(r"```sh\n(.*?)```", readme, re.S)):
        first = readme[: m.start()].count("\n") + 2
        lines = m.group(1).split("\n")
        k = 0
        while k < len(lines):
            start = k
            text = lines[k]
            while text.rstrip().endswith("\\") and k + 1 < len(lines):
                k += 1
                text = text.rstrip()[:-1] + " " + lines[k].strip()
            k += 1
            code, _, comment = text.partition(" #")
            if text.lstrip().startswith("#") or not code.strip():
                continue
            argv = shlex.split(code)
            # `[--json] [--svg hist.svg]`: optional parts, left out.
            argv = [a for a in argv if not (a.startswith("[") or a.endswith("]"))]
            out.append((first + start, block, argv, comment.strip()))
    return out


# What joins two commands on one line of a code block (run by a shell when present).
SHELL_OPERATORS = {"&&", "||", ";", "|"}

# The commands whose output does not depend on the machine: their figures are compared.
DETERMINISTIC = [["reproduce"], ["analyze"], ["simulate"], ["road", "check"]]
NUMBER = re.compile(r"(?<![\w.])[-+]?\d+(?:\.\d+)?(?![\w])")


def tables(readme: str):
    """(line, rows, lead paragraph) of each markdown table of the README, outside code blocks."""
    lines = readme.split("\n")
    fenced, out, k = False, [], 0
    while k < len(lines):
        if lines[k].startswith("```"):
            fenced = not fenced
        if fenced or not lines[k].startswith("|"):
            k += 1
            continue
        start = k
        while k < len(lines) and lines[k].startswith("|"):
            k += 1
        j = start - 1
        while j > 0 and not lines[j].strip():
            j -= 1
        lead = []
        while j >= 0 and lines[j].strip() and not lines[j].startswith("|"):
            lead.insert(0, lines[j])
            j -= 1
        out.append((start + 1, lines[start:k], " ".join(lead)))
    return out


def table_source(lead: str):
    """The deterministic rollplant command a table's lead paragraph names, else (None, why)."""
    named = []
    for code in re.findall(r"`([^`]+)`", lead):
        words = shlex.split(code)
        args = rollplant_args(words)
        if args is None and words[:1] == ["rollplant"]:
            args = words[1:]
        if args is None and any(words[: len(d)] == d for d in DETERMINISTIC):
            args = words
        if args:
            named.append(args)
    if not lead.rstrip().endswith(":"):
        return None, "no command introduces it (its lead paragraph does not end with ':')"
    runnable = [a for a in named
                if any(a[: len(d)] == d for d in DETERMINISTIC)
                or (a[:1] == ["test"] and "--lockstep" in a)]
    if len(runnable) == 1 and not any(re.fullmatch(r"[A-Z]", w) for w in runnable[0]):
        return runnable[0], None
    if any(re.fullmatch(r"[A-Z]", w) for a in runnable for w in a):
        return None, "its command is a template (R, B, V: one run per row)"
    if runnable:
        return None, f"its lead names {len(runnable)} commands"
    return None, "figures measured on a machine, or no command named"


def compare_table(rows, out: str):
    """What of a table's figures the output lacks (empty when all are there)."""
    body = [r for r in rows[2:]]
    printed = {l.strip() for l in out.splitlines()}
    if rows[0].strip() in printed:
        return [r for r in body if r.strip() not in printed]
    have = [float(n) for n in NUMBER.findall(out)]

    def shown(n: str) -> bool:
        # The README rounds (10.31 for 10.313) and may change the prefix (41.8 ms for 0.0418 s).
        places = len(n.partition(".")[2])
        x = float(n)
        # Within half a unit of its last digit (10.80 for a printed 10.795).
        return any(abs(y * scale - x) <= 0.5 * 10 ** -places * (1 + 1e-9)
                   for y in have for scale in (1, 1e3, 1e-3))
    return [f"{n} (in {r.strip()[:60]}...)" for r in body
            for n in NUMBER.findall(r) if not shown(n)]


def rollplant_args(argv):
    """The rollplant arguments of `cargo run --release -- ARGS`, else None."""
    if argv[:4] == ["cargo", "run", "--release", "--"]:
        return argv[4:]
    return None


def shortened(args):
    """`args` with a run-forever or long command shortened, and what was changed."""
    args = list(args)
    notes = []
    if args[:1] == ["run"] and "--duration" not in args:
        args += ["--duration", "3"]
        notes.append("--duration 3 (it runs until Ctrl-C)")
    if args[:1] == ["bench"] and "--foxglove" in args and "--duration" not in args:
        args += ["--duration", "3"]
        notes.append("--duration 3 (60 s with --foxglove)")
    if args[:1] == ["jitter"] and "--seconds" in args:
        i = args.index("--seconds")
        args[i + 1] = "1"
        notes.append("--seconds 1")
    return args, notes


def scratch() -> Path:
    d = Path(tempfile.mkdtemp(prefix="readme-check."))
    for name in ["hil-config", "dbc", "examples", "scripts", ".venv"]:
        if (REPO / name).exists():
            (d / name).symlink_to(REPO / name)
    (d / "my-rule.csv").write_text((REPO / "hil-config/maneuvers/step-steer.csv").read_text())
    (d / "my.toml").write_text((REPO / "hil-config/vehicle.toml").read_text())
    return d


def tail(text: str, n: int = 8) -> str:
    return "\n".join("      " + l for l in text.strip().splitlines()[-n:])


def main() -> int:
    argv = sys.argv[1:]
    binary = REPO / "target/release/rollplant"
    if "--rollplant" in argv:
        i = argv.index("--rollplant")
        binary = Path(argv[i + 1]).resolve()
        del argv[i : i + 2]
    readme = Path(argv[0]) if argv else REPO / "README.md"
    cwd = scratch()
    ran, failed, skipped = [], [], []
    background = None  # (line, process) of a `run` waiting for its partner
    found = commands(readme.read_text())
    for n, (line, block, words, comment) in enumerate(found):
        where = f"README.md:{line}"
        why = next((w for test, w in CANNOT if test(words)), None)
        if why:
            skipped.append((where, " ".join(words), why))
            continue
        args = rollplant_args(words)
        if args is not None and args[:1] == ["replay"] and "--log" in args:
            log = args[args.index("--log") + 1]
            if not (cwd / log).exists():
                skipped.append((where, " ".join(words),
                                f"replays {log}, which a command above that cannot run here writes"))
                continue
        notes = []
        if args is not None:
            args, notes = shortened(args)
            cmd = [str(binary)] + args
        elif any(w in SHELL_OPERATORS for w in words):
            # `scripts/build-fmu.sh && python ...`: a shell runs it, or the script would take
            # `&&` for its argument.
            cmd = ["bash", "-c", " ".join(w if w in SHELL_OPERATORS else shlex.quote(w)
                                          for w in words)]
        else:
            cmd = words
        shown = " ".join(words) + (f"   [{'; '.join(notes)}]" if notes else "")
        partner = (
            args is not None
            and args[:1] == ["run"]
            and n + 1 < len(found)
            and found[n + 1][1] == block
            and "two shells" in readme.read_text().splitlines()[line - 2]
        )
        if partner:
            # Serves the next command: it runs without --duration until that one ends.
            cmd = [str(binary)] + rollplant_args(words)
            shown = " ".join(words)
            background = (where, shown, subprocess.Popen(
                cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
            time.sleep(1.0)
            continue
        start = time.monotonic()
        # The repository's own scripts run in the checkout, rollplant in the scratch folder.
        here = cwd if args is not None else REPO
        try:
            p = subprocess.run(cmd, cwd=here, capture_output=True, text=True, timeout=TIMEOUT_S)
            code, out = p.returncode, p.stdout + p.stderr
        except subprocess.TimeoutExpired as e:
            code, out = None, f"no end after {TIMEOUT_S} s\n{e.stdout or ''}"
        except FileNotFoundError as e:
            code, out = None, str(e)
        took = time.monotonic() - start
        ok = code == 0
        realtime_campaign = args is not None and args[:1] == ["test"] and "--lockstep" not in args
        if realtime_campaign and code == 1:
            ok = "PASS" in out or "FAIL" in out
            notes.append("exit 1: a case failed in real time (verdicts printed)")
        (ran if ok else failed).append((where, shown, code, took, out))
        if background:
            bwhere, bshown, proc = background
            background = None
            proc.send_signal(signal.SIGINT)
            try:
                bout, _ = proc.communicate(timeout=10)
                bok = proc.returncode == 0
            except subprocess.TimeoutExpired:
                proc.kill()
                bout, bok = "no end 10 s after SIGINT", False
            (ran if bok else failed).append((bwhere, bshown + "   [until the next command ended, then SIGINT]",
                                             proc.returncode, took, bout))
    checked, differ, unchecked = [], [], []
    for line, rows, lead in tables(readme.read_text()):
        where = f"README.md:{line}"
        args, why = table_source(lead)
        if args is None:
            unchecked.append((where, why))
            continue
        p = subprocess.run([str(binary)] + args, cwd=cwd, capture_output=True, text=True,
                           timeout=TIMEOUT_S)
        missing = compare_table(rows, p.stdout) if p.returncode == 0 else [f"exit {p.returncode}"]
        (differ if missing else checked).append((where, " ".join(args), len(rows) - 2, missing))
    print(f"readme-check: {len(found)} commands in {readme}: {len(ran)} ran as written, "
          f"{len(failed)} failed, {len(skipped)} cannot run here")
    for where, shown, code, took, _ in ran:
        print(f"  ok     {where}: {shown}  ({took:.1f} s)")
    for where, shown, why in skipped:
        print(f"  cannot {where}: {shown}\n         {why}")
    for where, shown, code, took, out in failed:
        print(f"  FAILED {where}: {shown}  (exit {code}, {took:.1f} s)\n{tail(out)}")
    print(f"readme-check: {len(checked) + len(differ) + len(unchecked)} tables: {len(checked)} "
          f"match their command's output, {len(differ)} differ, {len(unchecked)} not compared")
    for where, shown, n, _ in checked:
        print(f"  same   {where}: {n} rows, from {shown}")
    for where, why in unchecked:
        print(f"  not    {where}: {why}")
    for where, shown, n, missing in differ:
        print(f"  DIFFER {where}: {n} rows, from {shown}; not in its output:")
        for m in missing[:10]:
            print(f"         {m}")
    if failed or differ:
        print(f"  what the commands wrote is kept in {cwd}")
        return 1
    shutil.rmtree(cwd)
    return 0


if __name__ == "__main__":
    sys.exit(main())
