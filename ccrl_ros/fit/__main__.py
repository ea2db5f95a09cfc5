"""``python -m ccrl_ros.fit``: the same as ``ccrl fit``."""
import sys

from ccrl_ros.fit.cli import main

sys.exit(main())
