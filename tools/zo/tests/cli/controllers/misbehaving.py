#!/usr/bin/env python3
"""A controller that breaks the contract on purpose, for zo's supervision tests: it runs
the example controller's link (examples/controllers/python/zo_contract.py) and, at
observation AT, does what MODE says. It writes its pid to PIDFILE first.

    misbehaving.py PIDFILE MODE AT
    MODE: exit0 | exit3 | hang | width | nan | stale | version | hello (a hello one observation too wide)
          | skip (no answer to the observations before AT, then a well-behaved controller)
"""

import os
import sys
import time

root = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(root, "..", "..", "..", "..", "..", "examples", "controllers", "python"))
import zo_contract  # noqa: E402


def main():
    pidfile, mode, at = sys.argv[1], sys.argv[2], int(sys.argv[3])
    with open(pidfile, "w") as f:
        f.write(str(os.getpid()))
    version = 99 if mode == "version" else zo_contract.CONTRACT_VERSION
    claimed = None
    if mode == "hello":
        claimed = int(os.environ["ZO_OBS_WIDTH"]) + 1
    link = zo_contract.ControllerLink(contract_version=version, claimed_obs_width=claimed)
    previous = None
    while (received := link.next()) is not None:
        seq, z, release, arrived = received
        action = [0.0] * link.act_width
        if mode == "skip" and seq < at:
            continue
        if seq == at:
            if mode == "exit0":
                return 0
            if mode == "exit3":
                return 3
            if mode == "hang":
                time.sleep(3600)
            if mode == "width":
                link.send(seq, action + [0.0], release, arrived)
                continue
            if mode == "nan":
                action[-1] = float("nan")
            if mode == "stale":
                link.send(previous, action, release, arrived)
                continue
        link.send(seq, action, release, arrived)
        previous = seq
    return 0


if __name__ == "__main__":
    sys.exit(main())
