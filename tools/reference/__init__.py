"""Our own PyTorch reference implementations of the networks HPPS runs.

Written from the forward-pass specification (shared/reference/networks.md), not copied from
the upstream repositories. The state_dict names and shapes match the official checkpoints, so
those load with ``strict=True``. Used offline only: to make golden tensors for the Rust parity
tests and to validate checkpoint exporters.
"""
