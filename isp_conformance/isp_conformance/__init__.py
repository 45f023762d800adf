"""Conformance check of a node claiming the hardware side of docs/INTERFACES.md.

:mod:`checker` is the node and the ``isp_conformance`` command; :mod:`items` the
pure evaluation of each item from what the checker recorded.
"""

__all__ = ["checker", "items"]
