# Copyright 2026 pm5dyn_ros contributors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.
"""
Check that a test run executed the whole suite: count its JUnit XML against a reference run.

``colcon test`` runs the suite under launch_testing's pytest plugin, where one module that
skips at import time ends the whole collection (``1 test, 0 failures, 1 skipped``), and a
run that collected nothing still looks green. So CI counts, module by module: the run must
hold at least the tests of the reference run (the machine's plain pytest, which has every
pip dependency) in every test module, and each skip in it must have a reason on the
allowed list. A launch_testing module counts as one test under the plugin (its
``generate_test_description``) however many cases it has. Prints the counts either way.
"""

import argparse
from collections import Counter
import sys
from typing import List, Tuple
from xml.etree import ElementTree


def counts(path: str) -> Tuple[Counter, Counter, List[str]]:
    """Return (cases per test module, launch tests per module, skip reasons) of a JUnit XML."""
    root = ElementTree.parse(path).getroot()
    cases = list(root.iter('testcase'))
    modules: Counter = Counter()
    launch: Counter = Counter()
    for case in cases:
        parts = case.get('classname', '').split('.') + [case.get('name', '')]
        module = next((p for p in parts if p.startswith('test_')), '?')
        modules[module] += 1
        launch[module] += case.get('name', '') == module  # launch_testing's one item
    reasons = [s.get('message', '') for case in cases for s in case.iter('skipped')]
    return modules, launch, reasons


def main(argv: List[str]) -> int:
    """Compare ``run`` against ``reference``; exit 1 when tests went missing."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    p.add_argument('run', help='JUnit XML of the run to check')
    p.add_argument('reference', help='JUnit XML of the reference run')
    p.add_argument('--allow-skip', action='append', default=[], metavar='WORD',
                   help='a skip whose reason contains WORD is allowed (repeatable)')
    args = p.parse_args(argv)
    modules, launch, reasons = counts(args.run)
    reference, _, _ = counts(args.reference)
    total = sum(modules.values())
    executed = total - len(reasons)
    print(f'executed {executed} of {total} tests ({len(reasons)} skipped) in {len(modules)} '
          f'modules; the reference run holds {sum(reference.values())} in {len(reference)}')
    for reason, n in sorted(Counter(reasons).items()):
        print(f'  skipped {n}: {reason}')
    bad = [r for r in reasons if not any(word in r for word in args.allow_skip)]
    short = {m: (modules[m], n) for m, n in reference.items()
             if modules[m] < n and not launch[m]}
    if short:
        print(f'FAIL: tests of the suite were not collected (module: run, reference): {short}')
        return 1
    if bad:
        print(f'FAIL: {len(bad)} skips without an allowed reason ({args.allow_skip})')
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
