"""``python -m ccrl_ros.cli.calibrate I --out config/worlds/world_I.yaml``: calibrate a paper
world's generated layout and write its world file; the work is engine/calibrate.py's."""
from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    """Calibrate the world ``argv`` names and write its world file (--out)."""
    from ccrl_ros import yaml_input
    from ccrl_ros.engine import calibrate as calibration
    from ccrl_ros.engine.calibrate import PAPER, calibrate
    parser = argparse.ArgumentParser(description=(calibration.__doc__ or '').splitlines()[0])
    parser.add_argument('world', choices=sorted(PAPER))
    parser.add_argument('--out', required=True, help='world file to write')
    parser.add_argument('--sessions', type=int, default=4000)
    parser.add_argument('--tolerance', type=float, default=2.0)
    parser.add_argument('--engine', default='numba', choices=('numba', 'reference'))
    args = parser.parse_args(argv)
    world, calib = calibrate(args.world, args.sessions, args.tolerance, engine=args.engine)
    data = world.to_mapping()
    data['calibration'] = calib
    header = (f'# World {args.world} of the paper: generated and calibrated by\n'
              f'#   python -m ccrl_ros.cli.calibrate {args.world} --out {args.out}\n'
              f'# (see ccrl_ros/core/worldgen.py and ccrl_ros/engine/calibrate.py).\n')
    with open(args.out, 'w', encoding='utf-8') as fh:
        fh.write(header)
        yaml_input.dump(data, fh, sort_keys=False, default_flow_style=None)
    print(f'wrote {args.out}: seed {world.generator["seed"]}, SP {calib["measured_sp"]} %')
    return 0


if __name__ == '__main__':
    sys.exit(main())
