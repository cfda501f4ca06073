"""`python -m bench` is the `vslam-bench` command."""

import sys

from bench.cli.main import main

if __name__ == "__main__":  # worker processes started by spawn import this module too
    sys.exit(main())
