#!/usr/bin/env python3
"""Closing summary of scripts/test.sh.

For each tree (NAME=DIR: main, asan): the suites its ctest registers are checked against
tests/expected_suites.txt (a suite that the list names but the tree lacks fails the run: a
test directory or a discovery that went missing cannot pass silently), then the JUnit
results of its ctest run (ctest-NAME.xml) are counted: passed, failed and skipped apart.
A suite is a GoogleTest suite (the test name without its last '.' part) or, for a test that
runs a command, the test's own name. The asan tree is the unit label only.

  test_summary.py --expected FILE main=build asan=build/asan
  test_summary.py --write-expected FILE main=build asan=build/asan   (regenerate the list)
"""
import argparse
import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

LABEL = {"main": None, "asan": "unit"}


def registered(tree, build):
    cmd = ["ctest", "--show-only=json-v1"]
    if LABEL.get(tree):
        cmd += ["-L", LABEL[tree]]
    out = subprocess.run(cmd, cwd=build, check=True, capture_output=True, text=True).stdout
    suites = set()
    for t in json.loads(out).get("tests", []):
        name = t["name"]
        command = " ".join(t.get("command") or [])
        if "--gtest_filter=" in command and "." in name:
            suites.add(name.rsplit(".", 1)[0])
        else:
            suites.add(name)
    return suites


def read_expected(path):
    want = {}
    for line in Path(path).read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        suite, trees = line.rsplit(None, 1)
        for tree in trees.split(","):
            want.setdefault(tree, set()).add(suite)
    return want


def results(xml_path):
    """(passed, failed, skipped names) from a ctest --output-junit file."""
    root = ET.parse(xml_path).getroot()
    passed, failed, skipped = [], [], []
    for case in root.iter("testcase"):
        name = case.get("name")
        status = case.get("status", "")
        if case.find("skipped") is not None or status in ("notrun", "disabled"):
            skipped.append(name)
        elif case.find("failure") is not None or case.find("error") is not None or status == "fail":
            failed.append(name)
        else:
            passed.append(name)
    return passed, failed, skipped


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--expected", help="the list to check against")
    ap.add_argument("--write-expected", help="write the list from the trees instead")
    ap.add_argument("trees", nargs="+", help="NAME=DIR, NAME one of main, asan")
    a = ap.parse_args()
    trees = dict(t.split("=", 1) for t in a.trees)

    found = {tree: registered(tree, build) for tree, build in trees.items()}
    if a.write_expected:
        by_suite = {}
        for tree, suites in found.items():
            for s in suites:
                by_suite.setdefault(s, []).append(tree)
        lines = ["# Suites scripts/test.sh expects in each tree (main: build/, asan: build/asan, unit label).",
                 "# A GoogleTest suite, or the name of a test that runs a command; regenerate with",
                 "#   python3 scripts/test_summary.py --write-expected tests/expected_suites.txt main=build asan=build/asan",
                 "# after adding or removing tests on purpose."]
        lines += [f"{s} {','.join(sorted(t))}" for s, t in sorted(by_suite.items())]
        Path(a.write_expected).write_text("\n".join(lines) + "\n")
        print(f"[test] wrote {len(by_suite)} suites to {a.write_expected}")
        return 0

    ok = True
    want = read_expected(a.expected)
    for tree in trees:
        missing = sorted(want.get(tree, set()) - found[tree])
        extra = sorted(found[tree] - want.get(tree, set()))
        if missing:
            ok = False
            print(f"[test] {tree}: {len(missing)} expected suites are not registered: {' '.join(missing)}")
        if extra:
            print(f"[test] {tree}: suites not in {a.expected} (add them): {' '.join(extra)}")

    total_p = total_f = total_s = 0
    for tree, build in trees.items():
        xml = Path(build) / f"ctest-{tree}.xml"
        if not xml.exists():
            ok = False
            print(f"[test] {tree}: no results ({xml} missing)")
            continue
        p, f, s = results(xml)
        total_p += len(p)
        total_f += len(f)
        total_s += len(s)
        print(f"[test] {tree}: {len(p)} passed, {len(f)} failed, {len(s)} skipped")
        for name in s:
            print(f"[test]   skipped: {name}")
        for name in f:
            print(f"[test]   FAILED: {name}")
    if total_p + total_f == 0:
        ok = False
        print("[test] no tests ran")
    print(f"{total_p} passed, {total_f} failed, {total_s} skipped")
    return 0 if ok and total_f == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
