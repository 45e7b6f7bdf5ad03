# Copyright 2026 pm5dyn_ros contributors
# Licensed under the Apache License, Version 2.0
"""Feedforward inverse dynamics of the 4-UPS-UPU 5-DOF parallel machine tool."""

__version__ = '0.1.0'
