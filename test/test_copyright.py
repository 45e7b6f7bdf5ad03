# Copyright 2026 pm5dyn_ros contributors
# Licensed under the Apache License, Version 2.0
"""License headers: ament_copyright under ROS 2; a header check elsewhere."""

import os

import pytest

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..')


@pytest.mark.copyright
@pytest.mark.linter
def test_copyright() -> None:
    """Every Python file starts with the copyright and Apache-2.0 license lines."""
    try:
        from ament_copyright.main import main
    except ImportError:
        missing = []
        for folder in ('pm5dyn_ros', 'test', 'launch', 'benchmarks'):
            for dirpath, _, names in os.walk(os.path.join(ROOT, folder)):
                for name in names:
                    if name.endswith('.py'):
                        path = os.path.join(dirpath, name)
                        with open(path) as f:
                            head = f.read(800)
                        if ('Copyright' not in head
                                or 'Apache License, Version 2.0' not in head):
                            missing.append(os.path.relpath(path, ROOT))
        assert not missing, 'no copyright/license header in: ' + ', '.join(missing)
        return
    rc = main(argv=['.', 'test'])
    assert rc == 0, 'Found errors'
