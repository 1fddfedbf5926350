"""ogmp: Oracle-Guided Multimodal Policies for agile legged-robot control.

Subpackages: :mod:`ogmp.models` (robot description, single-rigid-body model),
:mod:`ogmp.oracles` (modes, contact schedules, one module per oracle backend).
"""

__version__ = "0.1.0"
