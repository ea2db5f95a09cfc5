"""``python -m ccrl_ros.cli``: the same as ``ccrl``."""
import sys

from ccrl_ros.cli import main

sys.exit(main())
