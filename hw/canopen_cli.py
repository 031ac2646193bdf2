"""The CLI's side of the CANopen backend: ``twinrig run/reset <rig> --backend canopen://...``.

Kept apart from ``twinrig/commands_hw.py`` so that the CLI only branches here; every option is
checked (and the bus budget computed) before the bus is opened.
"""

from __future__ import annotations

import argparse

from hw.canopen_backend import CanopenActuators, CanopenOptions
from hw.canopen_bus import parse_canopen_url, parse_node_ids
from hw.rigs import RigSpec


def canopen_actuators(args: argparse.Namespace, spec: RigSpec,
                      feedback_timeout: float = 1.0) -> CanopenActuators:
    """The backend of ``--backend canopen://...`` with ``--node-ids``; nothing is sent yet.

    Raises:
        ParameterError: a bad URL or node id. BusBudgetExceeded: the rig's period cannot
        carry the cycle at the bitrate.
    """
    addr = parse_canopen_url(args.backend)
    ids = parse_node_ids(spec, getattr(args, "node_ids", None))
    paced = addr.interface not in ("udp_multicast", "virtual")
    return CanopenActuators(spec, addr, ids, CanopenOptions(feedback_timeout=feedback_timeout,
                                                            paced=paced))


def reset_drives(args: argparse.Namespace, spec: RigSpec) -> int:
    """``twinrig reset <rig> --backend canopen://...``: fault reset of every drive in FAULT."""
    act = canopen_actuators(args, spec)
    with act:
        said = act.reset_latch(args.reason)
    print(f"{spec.name} at {act.backend}: {said}")
    return 0
