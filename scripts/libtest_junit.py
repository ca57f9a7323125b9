#!/usr/bin/env python3
"""Turns the output of a libtest binary (`cargo test` on stable has no JUnit output) into a JUnit
XML file, so the kernel-CAN tests that run in the QEMU VM are reported beside nextest's.

Usage: libtest_junit.py SUITE_NAME LOG OUT.xml. Each `test NAME ... ok|FAILED|ignored` line is a
test case; a failure carries the test's own `---- NAME stdout ----` block. A log with no test
line at all (the VM did not boot, the binary did not build) is one failed case saying so."""

import re
import sys

from junitparser import Failure, JUnitXml, Skipped, TestCase, TestSuite

RESULT = re.compile(r"^test (\S+) \.\.\. (ok|FAILED|ignored)", re.M)
BLOCK = re.compile(r"^---- (\S+) stdout ----\n(.*?)(?=^---- \S+ stdout ----|^failures:\n\s*\n?\s*\S+|\Z)",
                   re.M | re.S)


def main() -> int:
    name, log_path, out = sys.argv[1:4]
    log = open(log_path, encoding="utf-8", errors="replace").read()
    blocks = dict(BLOCK.findall(log))
    suite = TestSuite(name)
    for test, outcome in RESULT.findall(log):
        case = TestCase(test, classname=name)
        if outcome == "FAILED":
            f = Failure("test failure")
            f.text = blocks.get(test, "")
            case.result = [f]
            case.system_err = blocks.get(test, "")
        elif outcome == "ignored":
            case.result = [Skipped("ignored")]
        suite.add_testcase(case)
    if not RESULT.search(log):
        case = TestCase("no test ran", classname=name)
        f = Failure(f"no test result in {log_path}: the run did not start (see the log)")
        case.result = [f]
        suite.add_testcase(case)
    suite.update_statistics()
    xml = JUnitXml()
    xml.add_testsuite(suite)
    xml.write(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
