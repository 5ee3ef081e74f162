"""``python -m sb3_c2f.benchmark``: see :mod:`sb3_c2f.benchmark.cli`."""

import sys

from sb3_c2f.benchmark.cli import main

if __name__ == "__main__":
    sys.exit(main())
