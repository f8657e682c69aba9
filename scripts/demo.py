#!/usr/bin/env python3
"""`make demo`: the paper's single-fault experiment through the node graph, recorded and analysed.

Runs scenario exp_single_fault (Le & Kang Sec. 6.3.1, Eq. 55: loss of effectiveness and bias on
joint 2 from t = 10 s while tracking Eq. 53 for 40 s) through the four-node graph in lockstep,
once with AFTC-SMC and once with AFTC-SSMC, each recorded to a rosbag2 MCAP bag, then prints the
analysis of both runs side by side (scripts/run_scenario.py does the work). Writes runs/demo/:
the two bags, exp_single_fault_aftc_smc_aftc_ssmc_summary.yaml and figures/. The demo owns
runs/demo/ and replaces what an earlier demo left there. Exit codes as run_scenario.py's (1: a
run failed its verdict or a node failed; 130: interrupted).
"""
import shutil
import sys
from pathlib import Path

import run_scenario
from ftc_ros_common.cli import ArgumentParser

OUT = Path(__file__).resolve().parents[1] / 'runs' / 'demo'


def main(argv=None):
    ArgumentParser(prog='demo.py', description=__doc__.split('\n\n')[0],
                   epilog=f'Writes {OUT}/ (replacing an earlier demo\'s).').parse_args(argv)
    if OUT.exists():
        shutil.rmtree(OUT)
    return run_scenario.main(['exp_single_fault', '--controller', 'aftc_smc', 'aftc_ssmc',
                              '--clock', 'lockstep', '--out', str(OUT),
                              '--plot', str(OUT / 'figures')])


if __name__ == '__main__':
    sys.exit(main())
