#!/usr/bin/env python3
"""Reads JUnit XML files (nextest's, or scripts/libtest_junit.py's) and prints one block per
failed test: its name, then why it failed (the panic message the test printed), so a CI log
or a stress run names each failure with its reason instead of "1 failed".

Usage: junit_failures.py FILE.xml... ; prints `N tests, F failed` last; exit status 0 (this only
reports; the runs themselves decide the exit status)."""

import re
import sys

from junitparser import Error, Failure, JUnitXml

PANIC = re.compile(r"panicked at ([^\n]+):\n(.*?)(?:\nnote: |\nstack backtrace:|\Z)", re.S)


def reason(case) -> str:
    text = "\n".join(filter(None, [case.system_err or "", case.system_out or ""]))
    # The first panic is the test's own (a test re-run in a network namespace panics again
    # outside it, saying only that it failed inside).
    found = PANIC.findall(text)
    if found:
        where, what = found[0]
        return f"{what.strip()}\n(at {where})"
    for r in case.result:
        if r.message:
            return r.message
    return "no message (see the test's output)"


def main() -> int:
    total = failed = 0
    for path in sys.argv[1:]:
        xml = JUnitXml.fromfile(path)
        suites = [xml] if xml._tag == "testsuite" else list(xml)
        for suite in suites:
            for case in suite:
                total += 1
                if any(isinstance(r, (Failure, Error)) for r in case.result):
                    failed += 1
                    name = f"{case.classname} {case.name}" if case.classname else case.name
                    why = reason(case).replace("\n", "\n    ")
                    print(f"FAILED {name}\n    {why}")
    print(f"{total} tests, {failed} failed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
