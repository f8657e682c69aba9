#!/usr/bin/env python3
"""Spectral radius of the sampled closed loop of every gain preset and law on the FARA-AT2 model.

    .venv/bin/python scripts/check_gain_stability.py [--dt 0.002 0.001 0.0005]

The loop of ftc_core.gains.closed_loop_stability (exact model cancellation, sat in its linear
region, ZOH plant, the discrete ESO, the Eq. 54 filter and the one-step estimate delay, the SSMC
xi integral), linearised at M(q) over a 3-point grid per joint of the joint range and at q = 0.
A radius >= 1 is unstable: the controller refuses such a set at that sample time.
"""
import yaml

from ftc_core.gains import (PRESETS_FILE, closed_loop_stability, configuration_grid,
                            load_preset, mass_matrices_at)
from ftc_core.robot_model import load_robot
from ftc_ros_common.cli import ArgumentParser


def main():
    parser = ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--dt', type=float, nargs='+', default=[0.002, 0.001, 0.0005],
                        help='sample times [s] (default 0.002 0.001 0.0005)')
    args = parser.parse_args()
    robot = load_robot()
    configurations = configuration_grid(robot.position_lower, robot.position_upper)
    configurations.append([0.0, 0.0, 0.0])
    matrices = mass_matrices_at(robot, configurations)
    with open(PRESETS_FILE, encoding='utf-8') as fh:
        names = list(yaml.safe_load(fh))
    print(f'{"preset":<18} {"law":<10} ' + ' '.join(f'dt={dt * 1e3:g} ms'.rjust(13)
                                                   for dt in args.dt))
    for name in names:
        preset = load_preset(name)
        for law, gains in preset.controllers.items():
            cells = []
            for dt in args.dt:
                rep = closed_loop_stability(preset.eso, gains, matrices, dt)
                verdict = '' if rep.spectral_radius < 1 else ' UNSTABLE'
                cells.append(f'{rep.spectral_radius:.5f}{verdict}'.rjust(13))
            print(f'{name:<18} {law:<10} ' + ' '.join(cells))


if __name__ == '__main__':
    main()
