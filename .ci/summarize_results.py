"""Summarise test-results/: pytest and rostest JUnit XML files plus checks.txt.

Prints one line per failing case and, last, "make test: N passed, N failed, N skipped".
Exits 1 when a case failed or when no test ran at all.
"""
import glob
import os
import sys
import xml.etree.ElementTree as ET


def junit_files(res):
    """Only files that are not copies of each other: pytest's, rostest's summaries and the
    rostest checkers' own results (rosunit-*.xml: rostest's summary reports a checker that
    failed its assertions as passed, only the checker's file has the failure)."""
    files = glob.glob(os.path.join(res, '*.xml'))
    files += glob.glob(os.path.join(res, 'rostest', '*', 'rostest-*.xml'))
    files += glob.glob(os.path.join(res, 'rostest', '*', 'rosunit-*.xml'))
    return sorted(files)


def main(res):
    passed = failed = skipped = 0
    failures = []
    for path in junit_files(res):
        try:
            root = ET.parse(path).getroot()
        except ET.ParseError as err:
            failed += 1
            failures.append('%s: unreadable result file (%s)' % (path, err))
            continue
        for case in root.iter('testcase'):
            name = '%s::%s' % (case.get('classname', ''), case.get('name', ''))
            if case.find('failure') is not None or case.find('error') is not None:
                failed += 1
                failures.append('%s (%s)' % (name, os.path.basename(path)))
            elif case.find('skipped') is not None:
                skipped += 1
            else:
                passed += 1
    checks = os.path.join(res, 'checks.txt')
    if os.path.exists(checks):
        with open(checks) as f:
            for line in f:
                status, _, name = line.strip().partition(' ')
                if status == 'PASS':
                    passed += 1
                elif status == 'SKIP':
                    skipped += 1
                elif status == 'FAIL':
                    failed += 1
                    failures.append(name)
    for f in failures:
        print('FAILED: %s' % f)
    print('make test: %d passed, %d failed, %d skipped' % (passed, failed, skipped))
    return 1 if failed or passed == 0 else 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else 'test-results'))
