"""`python -m bench` is the `vslam-bench` command."""

import sys

from bench.cli import main

sys.exit(main())
